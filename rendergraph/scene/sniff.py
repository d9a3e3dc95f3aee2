"""Looking at a mesh file's bytes before trimesh does: is it the format its suffix says, in an
encoding we read, and as long as its header claims?

trimesh, handed a file that is not what its name says, fails in ways that blame the wrong
thing: a UTF-16 OBJ or random bytes named ``.obj`` or ``.stl`` report ``No module named
'charset_normalizer'`` (its fallback for text that is not UTF-8), a binary STL cut short reads
as "empty", a PLY header announcing four billion vertices tries to allocate them.
:func:`sniff_mesh` reads the bytes once and says what is wrong in the file's own terms, with
the fix: "not a text OBJ file: binary data at byte 17", "UTF-16 text: re-save it as UTF-8",
"truncated binary STL: the header says 10 triangles (584 bytes), the file has 204 bytes".

Text formats (OBJ, OFF, ASCII PLY and STL, glTF) must be UTF-8; a UTF-8 byte-order mark is
dropped (Windows editors write one; it is still UTF-8).
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field

from rendergraph.errors import SceneError
from rendergraph.textfile import BOMS as _BOMS
from rendergraph.textfile import UTF8_BOM as _UTF8_BOM
from rendergraph.textfile import decode_text

__all__ = ["Sniffed", "sniff_mesh", "check_text"]


def check_text(data: bytes, fmt: str, shown: str, *, offset: int = 0) -> str:
    """``data`` decoded as UTF-8 (:func:`rendergraph.textfile.decode_text` for a mesh format
    named by its suffix), or a :class:`SceneError` saying why it is not such text."""
    return decode_text(data, _NAMES.get(fmt, fmt.upper()), shown, SceneError, suffix=fmt, offset=offset)

_NAMES = {"obj": "OBJ", "off": "OFF", "ply": "PLY", "stl": "STL", "gltf": "glTF", "glb": "GLB", "mtl": "MTL",
          "dae": "Collada", "zae": "zipped Collada", "3mf": "3MF"}
_PLY_TYPES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}
_PLY_HEADER_MAX = 1 << 16  # a PLY header is a few hundred bytes; this bounds the search for end_header


@dataclass
class Sniffed:
    """What :func:`sniff_mesh` found.

    Attributes:
        data: the bytes to hand trimesh (a UTF-8 byte-order mark or bytes past a binary
            STL's triangles removed).
        repairs: what was changed, for the one warning (empty when nothing was).
        text: the decoded text, for text formats (OBJ, OFF, glTF), else ``None``.
    """

    data: bytes
    repairs: list[str] = field(default_factory=list)
    text: str | None = None


def _fail(shown: str, message: str, hint: str) -> SceneError:
    return SceneError(message, file=shown, hint=hint)


def sniff_mesh(data: bytes, fmt: str, shown: str) -> Sniffed:
    """Check a mesh file's bytes against its format (``"obj"``, ``"off"``, ``"ply"``, ``"stl"``;
    ``"dae"`` must start with an XML tag, ``"zae"`` and ``"3mf"`` be zip archives; glTF is
    checked by :mod:`rendergraph.scene.gltfdoc`).

    Raises:
        SceneError: empty, binary where text belongs (or the reverse), the wrong encoding, a
            header that does not match the format, or counts the file's size cannot hold.
    """
    name = _NAMES.get(fmt, fmt.upper())
    if not data:
        raise _fail(shown, "the file is empty (0 bytes)", hint=f"re-export the {name} file")
    if fmt == "stl":
        return _stl(data, shown)
    if fmt == "ply":
        return _ply(data, shown)
    if fmt in ("obj", "off", "gltf"):
        text = check_text(data, fmt, shown)
        if fmt == "off":
            _off(text, shown)
        return Sniffed(data.removeprefix(_UTF8_BOM), [], text)
    if fmt == "dae" and not data.removeprefix(_UTF8_BOM).lstrip()[:1] == b"<":
        raise _fail(shown, f"not a Collada file: it starts with {data[:12]!r}, not an XML tag",
                    hint="a .dae file is XML; check that it really is one (a zipped one is .zae)")
    if fmt in ("zae", "3mf") and not data.startswith(b"PK\x03\x04"):
        raise _fail(shown, f"not a {name} file: it starts with {data[:8]!r}, not a zip archive's 'PK'",
                    hint=f"a .{fmt} file is a zip archive; check that it really is one")
    return Sniffed(data)


def _off(text: str, shown: str) -> None:
    tokens = re.sub(r"#[^\n]*", "", text).split()
    if not tokens or not tokens[0].endswith("OFF"):
        first = tokens[0][:20] if tokens else ""
        raise _fail(shown, f"not an OFF file: it starts with {first!r}, not 'OFF'",
                    hint="check that it really is an OFF file")
    counts = tokens[1:4]
    if len(counts) < 3 or not all(t.isdigit() for t in counts):
        got = " ".join(counts[:3])
        raise _fail(shown, f"the OFF header's counts are {got!r}, not three non-negative integers (vertices faces "
                    "edges)", hint="re-export the file")
    n_vertices, n_faces = int(counts[0]), int(counts[1])
    need = 3 * n_vertices + 4 * n_faces  # every face at least "3 i j k"
    have = len(tokens) - 4
    if have < need:
        raise _fail(shown, f"truncated OFF: the header says {n_vertices} vertices and {n_faces} faces, which takes at "
                    f"least {need} numbers, but the file holds {have}",
                    hint="the file was cut short, or its header is wrong; re-export it")


def _stl(data: bytes, shown: str) -> Sniffed:
    n = len(data)
    count = struct.unpack_from("<I", data, 80)[0] if n >= 84 else None
    expect = 84 + 50 * count if count is not None else None
    if n == expect:
        return Sniffed(data)  # binary, whatever its 80-byte header says (some start with "solid")
    if data.startswith(tuple(bom for bom, _ in _BOMS)):
        check_text(data, "stl", shown)  # raises: UTF-16 or UTF-32 text
    head = data[:1024].removeprefix(_UTF8_BOM).lstrip()
    if head[:5].lower() == b"solid" and (b"facet" in head or b"endsolid" in head or n < 84):
        check_text(data, "stl", shown)
        return Sniffed(data.removeprefix(_UTF8_BOM))  # ASCII STL
    if count is None:
        raise _fail(shown, f"truncated binary STL: {n} bytes, less than its 84-byte header",
                    hint="the file was cut short; re-export it")
    if n < expect:
        whole = (n - 84) // 50
        raise _fail(shown, f"truncated binary STL (or not an STL): its header says {count} triangles "
                    f"({expect} bytes), but the file has {n} bytes ({whole} whole triangle{'s' if whole != 1 else ''})",
                    hint="the file was cut short; re-export it")
    extra = n - expect
    return Sniffed(data[:expect], [f"ignored {extra} bytes after the {count} triangles its header announces"])


def _ply(data: bytes, shown: str) -> Sniffed:
    if data.startswith(tuple(bom for bom, _ in _BOMS)):
        check_text(data, "ply", shown)  # raises: a UTF-16 or UTF-32 header
    if data.startswith(_UTF8_BOM):
        data = data[len(_UTF8_BOM):]
    if not (data.startswith(b"ply\n") or data.startswith(b"ply\r\n")):
        raise _fail(shown, f"not a PLY file: it starts with {data[:12]!r}, not 'ply'",
                    hint="check that it really is a PLY file")
    end = re.search(rb"end_header[ \t]*\r?\n", data[:_PLY_HEADER_MAX])
    if end is None:
        raise _fail(shown, f"no 'end_header' line in the first {_PLY_HEADER_MAX} bytes: the header is cut short or "
                    "damaged", hint="re-export the file")
    header = check_text(data[:end.end()], "ply", shown)
    body = data[end.end():]
    fmt = None
    elements: list[tuple[str, int, list[tuple[int, int]]]] = []  # name, count, [(fixed bytes, list count bytes)]
    for lineno, line in enumerate(header.splitlines(), 1):
        words = line.split()
        if not words or words[0] in ("ply", "comment", "obj_info", "end_header"):
            continue
        where = f"PLY header line {lineno} ({line.strip()[:40]!r})"
        if words[0] == "format":
            if len(words) < 2 or words[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise _fail(shown, f"{where}: unknown format", hint="the format is ascii, binary_little_endian or "
                                                                     "binary_big_endian")
            fmt = words[1]
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise _fail(shown, f"{where}: an element needs a name and a non-negative count",
                            hint="re-export the file")
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property":
            if not elements:
                raise _fail(shown, f"{where}: a property before any element", hint="re-export the file")
            if len(words) == 5 and words[1] == "list" and words[2] in _PLY_TYPES and words[3] in _PLY_TYPES:
                elements[-1][2].append((0, _PLY_TYPES[words[2]]))
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                elements[-1][2].append((_PLY_TYPES[words[1]], 0))
            else:
                raise _fail(shown, f"{where}: not a valid property declaration",
                            hint=f"property types are {', '.join(sorted(set(_PLY_TYPES)))}")
        else:
            raise _fail(shown, f"{where}: unknown header keyword", hint="re-export the file")
    if fmt is None:
        raise _fail(shown, "the PLY header has no 'format' line", hint="re-export the file")
    described = ", ".join(f"{name} {count}" for name, count, _ in elements) or "no elements"
    if fmt == "ascii":
        body = check_text(body, "ply", shown, offset=end.end())
        need = sum(count * len(props) for _, count, props in elements)  # a list property is at least its count
        have = len(body.split())
        if have < need:
            raise _fail(shown, f"truncated ASCII PLY: the header's element counts ({described}) take at least {need} "
                        f"numbers, but the file holds {have}", hint="the file was cut short; re-export it")
    else:
        need = sum(count * sum(fixed + list_count for fixed, list_count in props) for _, count, props in elements)
        if len(body) < need:
            raise _fail(shown, f"truncated binary PLY: the header's element counts ({described}) take at least {need} "
                        f"bytes after the header, but the file has {len(body)}", hint="the file was cut short; re-export it")
    return Sniffed(data)
