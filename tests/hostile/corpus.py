"""The hostile-input corpus: malformed files the way users bring them, each with its expected outcome.

Every case is built here from a few lines of code (no binary fixtures in the repository), is
written to disk as real files by the tests (``tmp_path``) or by ``make_corpus.py`` (to look at
them, or feed them to the CLI by hand), and declares one outcome class:

* ``RENDERED``: exit 0, no warning, an image with something drawn in it;
* ``ERROR``: exit 2, one line ``rendergraph: error: ...`` naming the file and matching
  ``expect`` (the problem), no traceback;
* ``REPAIRED``: exit 0 with exactly one warning line naming the file and matching ``expect``
  (the documented repair).

A case's first file is the one handed to the command; the rest sit beside it (an MTL, a
``.bin``).  Mesh, glTF and scene-file cases are given with ``--scene``; graph cases are the
graph itself.
"""

from __future__ import annotations

import base64
import io
import json
import math
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

RENDERED, ERROR, REPAIRED = "rendered", "error", "repaired"

#: The small graph every mesh and scene case renders through (8x8 G-buffer, Phong, tonemap).
TINY_GRAPH = {
    "format": "rendergraph.graph", "version": 1, "name": "tiny", "scene": "builtin:teapot",
    "nodes": [
        {"id": "scene", "pass": "scene", "params": {"width": 8, "height": 8}},
        {"id": "gb", "pass": "gbuffer", "inputs": {"scene": "scene.scene"}},
        {"id": "lit", "pass": "phong", "inputs": {
            "scene": "scene.scene", "position": "gb.position", "normal": "gb.normal", "albedo": "gb.albedo",
            "ambient": "gb.ambient", "specular": "gb.specular", "shininess": "gb.shininess", "mask": "gb.mask"}},
        {"id": "tm", "pass": "tonemap", "inputs": {"color": "lit.color"}},
    ],
    "outputs": ["tm.image"],
}


@dataclass(frozen=True)
class Case:
    """One hostile input: the files to write, the outcome class and the message it must match."""

    id: str
    files: dict[str, bytes]
    outcome: str
    expect: str = ""
    kind: str = "scene"  # "scene": passed with --scene; "graph": the graph file itself
    args: tuple[str, ...] = field(default=())  # extra CLI arguments
    names: str = ""  # what the message must name; default: the main file

    @property
    def named(self) -> str:
        return self.names or self.main

    @property
    def main(self) -> str:
        return next(iter(self.files))

    def write(self, folder: Path) -> Path:
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in self.files.items():
            (folder / name).write_bytes(data)
        return folder / self.main


def _text(s: str) -> bytes:
    return s.encode("utf-8")


# -- OBJ -----------------------------------------------------------------------------------

TRI_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
QUAD_OBJ = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n"


def _obj_cases() -> Iterator[Case]:
    yield Case("obj-triangle", {"tri.obj": _text(TRI_OBJ)}, RENDERED)
    yield Case("obj-quad-with-normals", {"quad.obj": _text(QUAD_OBJ)}, RENDERED)
    yield Case("obj-crlf", {"crlf.obj": _text(TRI_OBJ.replace("\n", "\r\n"))}, RENDERED)
    yield Case("obj-utf8-bom", {"bom.obj": b"\xef\xbb\xbf" + _text(TRI_OBJ)}, RENDERED)
    yield Case("obj-relative-indices", {"rel.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n")}, RENDERED)
    poly = "".join(f"v {math.cos(k / 10):.6f} {math.sin(k / 10):.6f} 0\n" for k in range(60))
    face = "f " + " ".join(str(k + 1) for k in range(60)) + "\n"
    yield Case("obj-60-gon", {"poly.obj": _text(poly + face)}, RENDERED)
    yield Case("obj-1MB-comment-line", {"long.obj": _text("# " + "x" * (1 << 20) + "\n" + TRI_OBJ)}, RENDERED)
    yield Case("obj-last-line-cut", {"cut.obj": _text(TRI_OBJ + "v 0 0 1\nf 1 2 3\nf 2 3")}, REPAIRED,
               r"the last line \(line 7, 'f 2 3'\) is incomplete, as if the file were cut short: ignored it")
    yield Case("obj-unknown-statements", {"extra.obj": _text("o thing\ns 1\ng grp\ncstype bspline\n" + TRI_OBJ)},
               RENDERED)
    yield Case("obj-coordinates-1e14", {"far.obj": _text("v 1e14 0 0\nv 0 1e14 0\nv 0 0 0\nf 1 2 3\n")}, RENDERED)
    yield Case("obj-coordinates-1e-20", {"small.obj": _text("v 1e-20 0 0\nv 0 1e-20 0\nv 0 0 0\nf 1 2 3\n")},
               RENDERED)
    yield Case("obj-utf16-bom", {"u16.obj": TRI_OBJ.encode("utf-16")}, ERROR, r"UTF-16 text.*re-save it as UTF-8")
    yield Case("obj-utf16le-no-bom", {"u16le.obj": TRI_OBJ.encode("utf-16-le")}, ERROR,
               r"UTF-16 text \(every other byte is zero\)")
    yield Case("obj-utf16be-no-bom", {"u16be.obj": TRI_OBJ.encode("utf-16-be")}, ERROR, r"UTF-16 text")
    yield Case("obj-utf32", {"u32.obj": TRI_OBJ.encode("utf-32")}, ERROR, r"UTF-32 text")
    yield Case("obj-latin1-comment", {"latin1.obj": ("# café\n" + TRI_OBJ).encode("latin-1")}, ERROR,
               r"not UTF-8 text: byte 0xe9 at byte 5 \(line 1\)")
    yield Case("obj-random-bytes", {"random.obj": _random(2000, 1)}, ERROR, r"not a text OBJ file: binary data at byte")
    yield Case("obj-nul-in-the-middle", {"nul.obj": _text(TRI_OBJ[:20]) + b"\x00\x00" + _text(TRI_OBJ[20:])}, ERROR,
               r"binary data at byte 20 \(0x00, line 3\)")
    yield Case("obj-empty", {"empty.obj": b""}, ERROR, r"the file is empty \(0 bytes\)")
    yield Case("obj-comments-only", {"comments.obj": _text("# nothing\n# here\n")}, ERROR, r"the mesh is empty")
    yield Case("obj-vertices-only", {"verts.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")}, ERROR,
               r"the mesh is empty: no triangles")
    yield Case("obj-points-only", {"points.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\np 1 2 3\n")}, ERROR,
               r"no triangles in the file \(only vertices without faces\)")
    yield Case("obj-lines-only", {"lines.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2 3\n")}, ERROR,
               r"no triangles in the file")
    yield Case("obj-nan-vertex", {"nan.obj": _text("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")}, ERROR,
               r"1 of 3 vertices have NaN or Inf coordinates")
    yield Case("obj-inf-vertex", {"inf.obj": _text("v inf 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")}, ERROR,
               r"NaN or Inf coordinates")
    yield Case("obj-1e300-vertex", {"huge.obj": _text("v 1e300 0 0\nv 0 1e300 0\nv 0 0 0\nf 1 2 3\n")}, ERROR,
               r"2 of 3 have coordinates beyond \+-1e\+15")
    yield Case("obj-1e16-vertex", {"big.obj": _text("v 1e16 0 0\nv 0 1 0\nv 0 0 0\nf 1 2 3\n")}, ERROR,
               r"coordinates beyond \+-1e\+15")
    yield Case("obj-1e-200-across", {"tiny.obj": _text("v 1e-200 0 0\nv 0 1e-200 0\nv 0 0 0\nf 1 2 3\n")}, ERROR,
               r"is only 1.41e-200 across, smaller than 1e-30")
    yield Case("obj-index-zero", {"zero.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n")}, ERROR,
               r"line 4: face index out of range: v index 0")
    yield Case("obj-index-past-end", {"past.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")}, ERROR,
               r"line 4: face index out of range: v index 9, but only 3 'v' lines")
    yield Case("obj-negative-index-past-start", {"neg.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 -2 -1\n")},
               ERROR, r"v index -4")
    yield Case("obj-vt-index-zero", {"vt0.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/0 2/1 3/1\n")},
               ERROR, r"vt index 0")
    yield Case("obj-letters-for-coordinates", {"abc.obj": _text("v a b c\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")}, ERROR,
               r"line 1: 'v a b c': 'a' is not a number")
    yield Case("obj-2d-vertices", {"v2.obj": _text("v 0 0\nv 1 0\nv 0 1\nf 1 2 3\n")}, ERROR,
               r"line 1: 'v 0 0' has 2 of the 3 coordinates")
    yield Case("obj-letter-in-face", {"fx.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n")}, ERROR,
               r"line 4: 'f 1 2 x': face corner 'x'")
    yield Case("obj-all-degenerate", {"flat.obj": _text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")}, ERROR,
               r"all 1 triangles have zero area")
    # A model file opens as other viewers open it: what it names and is missing is one warning;
    # a scene file that says "missing_textures": "error" (or render --strict) makes it an error.
    yield Case("obj-mtllib-missing", {"nomtl.obj": _text("mtllib gone.mtl\n" + TRI_OBJ)}, REPAIRED,
               r"1 material library could not be used; its faces render with the default material: .*nomtl.obj: "
               r"material library 'gone.mtl' not found")
    yield Case("obj-mtllib-missing-strict", {"strict.json": _strict_scene("nomtl.obj"),
                                             "nomtl.obj": _text("mtllib gone.mtl\n" + TRI_OBJ)}, ERROR,
               r"material library 'gone.mtl' not found", names="nomtl.obj")
    yield Case("obj-mtl-binary", {"binmtl.obj": _text("mtllib bin.mtl\nusemtl m\n" + TRI_OBJ),
                                  "bin.mtl": b"newmtl m\n\x00\x01garbage"}, ERROR,
               r"bin.mtl: not a text MTL file: binary data at byte 9", names="bin.mtl")
    yield Case("obj-mtl-letters-for-colour", {"kd.obj": _text("mtllib kd.mtl\nusemtl m\n" + TRI_OBJ),
                                              "kd.mtl": _text("newmtl m\nKd x y z\n")}, ERROR,
               r"kd.mtl: line 2: cannot read 'Kd x y z'", names="kd.mtl")
    yield Case("obj-mtl-nan-colour", {"nanmtl.obj": _text("mtllib nan.mtl\nusemtl m\n" + TRI_OBJ),
                                      "nan.mtl": _text("newmtl m\nKd nan 1 1\n")}, ERROR,
               r"nan.mtl: material 'm' diffuse must be finite", names="nan.mtl")
    yield Case("obj-mtl-texture-missing", {"tex.obj": _text("mtllib tex.mtl\nusemtl m\n" + TRI_OBJ),
                                           "tex.mtl": _text("newmtl m\nmap_Kd gone.png\n")}, REPAIRED,
               r"tex.mtl: line 2: material 'm': texture 'gone.png' not found", names="tex.mtl")
    yield Case("obj-mtl-texture-missing-strict", {"stex.json": _strict_scene("tex.obj"),
                                                  "tex.obj": _text("mtllib tex.mtl\nusemtl m\n" + TRI_OBJ),
                                                  "tex.mtl": _text("newmtl m\nmap_Kd gone.png\n")}, ERROR,
               r"tex.mtl: line 2: material 'm': texture 'gone.png' not found", names="tex.mtl")
    yield Case("obj-mtl-texture-not-an-image", {"badtex.obj": _text("mtllib badtex.mtl\nusemtl m\n" + TRI_OBJ),
                                                "badtex.mtl": _text("newmtl m\nmap_Kd junk.png\n"),
                                                "junk.png": _random(300, 2)}, REPAIRED,
               r"material 'm': cannot read texture 'junk.png'", names="badtex.mtl")
    yield Case("obj-usemtl-undefined-no-mtllib", {"usemtl.obj": _text("usemtl nothere\n" + TRI_OBJ)}, REPAIRED,
               r"usemtl 'nothere' \(line 1\) names no material anywhere: the file has no mtllib line; those "
               r"faces render with the default material")
    yield Case("obj-usemtl-undefined-in-mtl", {"blue.obj": _text("mtllib red.mtl\nusemtl blue\n" + TRI_OBJ),
                                               "red.mtl": _text("newmtl red\nKd 1 0 0\n")}, REPAIRED,
               r"usemtl 'blue' \(line 2\) names no material in red.mtl \(defined: 'red'\)")
    yield Case("obj-some-degenerate", {"deg.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\n")},
               REPAIRED, r"mesh 'deg': dropped 1 zero-area triangles")
    yield Case("obj-zero-normals", {"vn0.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 0\nf 1//1 2//1 3//1\n")},
               REPAIRED, r"replaced 3 zero-length or non-finite normals")
    yield Case("obj-nan-uv", {"vtnan.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt nan nan\nvt 0 0\nvt 1 1\n"
                                                 "f 1/1 2/2 3/3\n")}, REPAIRED,
               r"zeroed 1 non-finite texture coordinates")
    yield Case("obj-vt-refs-without-vt", {"novt.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/5 2/6 3/7\n")},
               REPAIRED, r"faces refer to texture coordinates \('vt', first on line 4\) but the file has none")
    yield Case("obj-vn-refs-without-vn", {"novn.obj": _text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1//5 2//6 3//7\n")},
               REPAIRED, r"faces refer to normals \('vn', first on line 4\) but the file has none")
    two = ("mtllib two.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nv 1.5 0 0\nv 2.5 0 0\nv 1.5 1 0\n"
           "usemtl a\nf 1 2 3\nf 1 2 4\nusemtl b\nf 5 6 7\nf 5 6 5\n")
    mtl = "newmtl a\nKd 1 0 0\nnewmtl b\nKd 0 1 0\n"
    yield Case("obj-two-parts-both-repaired-one-warning", {"two.obj": _text(two), "two.mtl": _text(mtl)},
               REPAIRED, r"mesh 'two/a': dropped 1 zero-area triangles; mesh 'two/b': dropped 1 zero-area triangles")


# -- STL -----------------------------------------------------------------------------------

_STL_DTYPE = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])


def _stl(triangles: np.ndarray, *, header: bytes = b"binary stl", count: int | None = None) -> bytes:
    rec = np.zeros(len(triangles), dtype=_STL_DTYPE)
    rec["v"] = triangles
    n = len(triangles) if count is None else count
    return header.ljust(80, b"\0")[:80] + struct.pack("<I", n) + rec.tobytes()


TRI = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], dtype=np.float64)
TWO = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0], [0, 1, 0]]], dtype=np.float64)
ASCII_STL = ("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n"
             "endsolid t\n")


def _stl_cases() -> Iterator[Case]:
    yield Case("stl-binary", {"tri.stl": _stl(TWO)}, RENDERED)
    yield Case("stl-binary-header-says-solid", {"solid.stl": _stl(TWO, header=b"solid but binary")}, RENDERED)
    yield Case("stl-ascii", {"ascii.stl": _text(ASCII_STL)}, RENDERED)
    yield Case("stl-ascii-utf8-bom", {"bom.stl": b"\xef\xbb\xbf" + _text(ASCII_STL)}, RENDERED)
    yield Case("stl-truncated", {"cut.stl": _stl(TWO)[:-30]}, ERROR,
               r"truncated binary STL \(or not an STL\): its header says 2 triangles \(184 bytes\), but the file has "
               r"154 bytes \(1 whole triangle\)")
    yield Case("stl-count-4e9", {"count.stl": _stl(TRI, count=4_000_000_000)}, ERROR,
               r"its header says 4000000000 triangles")
    yield Case("stl-shorter-than-header", {"short.stl": b"\0" * 40}, ERROR,
               r"truncated binary STL: 40 bytes, less than its 84-byte header")
    yield Case("stl-trailing-bytes", {"pad.stl": _stl(TWO) + b"\0" * 7}, REPAIRED,
               r"ignored 7 bytes after the 2 triangles its header announces")
    yield Case("stl-no-triangles", {"none.stl": _stl(TRI[:0])}, ERROR, r"the mesh is empty")
    nan = TWO.copy()
    nan[0, 0, 0] = np.nan
    yield Case("stl-nan", {"nan.stl": _stl(nan)}, ERROR, r"NaN or Inf coordinates")
    inf = TWO.copy()
    inf[1, 2, 1] = np.inf
    yield Case("stl-inf", {"inf.stl": _stl(inf)}, ERROR, r"NaN or Inf coordinates")
    yield Case("stl-1e30", {"big.stl": _stl(TWO * 1e30)}, ERROR, r"beyond \+-1e\+15")
    yield Case("stl-all-degenerate", {"flat.stl": _stl(np.zeros((2, 3, 3)))}, ERROR, r"all \d triangles have zero "
                                                                                    r"area|the mesh is empty")
    yield Case("stl-ascii-missing-vertex", {"bad.stl": _text(ASCII_STL.replace("vertex 0 1 0\n", ""))}, ERROR,
               r"cannot parse the file")
    yield Case("stl-ascii-utf16", {"u16.stl": ASCII_STL.encode("utf-16")}, ERROR, r"UTF-16 text")
    yield Case("stl-random-bytes", {"random.stl": _random(2000, 3)}, ERROR,
               r"truncated binary STL \(or not an STL\)")
    yield Case("stl-empty", {"empty.stl": b""}, ERROR, r"the file is empty")


# -- PLY -----------------------------------------------------------------------------------

def _ply(fmt: str, vertices: np.ndarray, faces: np.ndarray, *, n_vertices: int | None = None,
         n_faces: int | None = None, extra_header: str = "") -> bytes:
    nv = len(vertices) if n_vertices is None else n_vertices
    header = (f"ply\nformat {fmt} 1.0\n{extra_header}element vertex {nv}\n"
              "property float x\nproperty float y\nproperty float z\n"
              f"element face {len(faces) if n_faces is None else n_faces}\nproperty list uchar int vertex_indices\n"
              "end_header\n")
    if fmt == "ascii":
        body = "".join(" ".join(f"{c:g}" for c in v) + "\n" for v in vertices)
        body += "".join(f"{len(f)} " + " ".join(str(i) for i in f) + "\n" for f in faces)
        return _text(header + body)
    end = "<" if fmt == "binary_little_endian" else ">"
    body = np.asarray(vertices, dtype=f"{end}f4").tobytes()
    for f in faces:
        body += struct.pack(f"{end}B{len(f)}i", len(f), *f)
    return _text(header) + body


V3 = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float64)
F1 = np.array([[0, 1, 2]])


def _ply_cases() -> Iterator[Case]:
    yield Case("ply-ascii", {"a.ply": _ply("ascii", V3, F1)}, RENDERED)
    yield Case("ply-binary-le", {"le.ply": _ply("binary_little_endian", V3, F1)}, RENDERED)
    yield Case("ply-binary-be", {"be.ply": _ply("binary_big_endian", V3, F1)}, RENDERED)
    yield Case("ply-with-comments", {"c.ply": _ply("ascii", V3, F1, extra_header="comment made by hand\n")}, RENDERED)
    yield Case("ply-binary-truncated", {"cut.ply": _ply("binary_little_endian", V3, F1)[:-20]}, ERROR,
               r"truncated binary PLY: the header's element counts \(vertex 3, face 1\) take at least 37 bytes")
    yield Case("ply-vertex-count-4e9", {"count.ply": _ply("binary_little_endian", V3, F1, n_vertices=4_000_000_000)},
               ERROR, r"truncated binary PLY: the header's element counts \(vertex 4000000000, face 1\)")
    yield Case("ply-ascii-count-1e9", {"acount.ply": _ply("ascii", V3, F1, n_vertices=1_000_000_000)}, ERROR,
               r"truncated ASCII PLY")
    yield Case("ply-no-end-header", {"noend.ply": _text("ply\nformat ascii 1.0\nelement vertex 3\n")}, ERROR,
               r"no 'end_header' line")
    yield Case("ply-unknown-format", {"fmt.ply": _ply("ascii", V3, F1).replace(b"format ascii", b"format utf8")},
               ERROR, r"PLY header line 2 \('format utf8 1.0'\): unknown format")
    yield Case("ply-bad-property-type", {"prop.ply": _ply("ascii", V3, F1).replace(b"property float x",
                                                                                   b"property quad x")},
               ERROR, r"not a valid property declaration")
    yield Case("ply-count-not-a-number", {"nan_count.ply": _ply("ascii", V3, F1).replace(b"element vertex 3",
                                                                                        b"element vertex three")},
               ERROR, r"an element needs a name and a non-negative count")
    yield Case("ply-face-index-past-end", {"oor.ply": _ply("ascii", V3, np.array([[0, 1, 7]]))}, ERROR,
               r"vertex indices outside \[0, 3\)|index")
    yield Case("ply-negative-face-index", {"negidx.ply": _ply("binary_little_endian", V3, np.array([[0, 1, -1]]))},
               ERROR, r"vertex indices outside \[0, 3\)|index")
    yield Case("ply-nan-vertex", {"nan.ply": _ply("binary_little_endian", np.array([[np.nan, 0, 0], [1, 0, 0],
                                                                                   [0, 1, 0]]), F1)},
               ERROR, r"NaN or Inf coordinates")
    yield Case("ply-vertices-only", {"pts.ply": _ply("ascii", V3, F1[:0])}, ERROR, r"the mesh is empty")
    yield Case("ply-not-ply", {"notply.ply": _text("hello\n")}, ERROR, r"not a PLY file: it starts with b'hello")
    yield Case("ply-utf16", {"u16.ply": _ply("ascii", V3, F1).decode().encode("utf-16")}, ERROR, r"UTF-16 text")
    yield Case("ply-random-bytes", {"random.ply": _random(2000, 4)}, ERROR, r"not a PLY file")
    yield Case("ply-empty", {"empty.ply": b""}, ERROR, r"the file is empty")
    yield Case("ply-ascii-binary-body", {"binbody.ply": _ply("ascii", V3, F1)[:-4] + b"\x00\x01\x02\n"}, ERROR,
               r"not a text PLY file: binary data at byte")


# -- OFF -----------------------------------------------------------------------------------

TRI_OFF = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"


def _off_cases() -> Iterator[Case]:
    yield Case("off-triangle", {"tri.off": _text(TRI_OFF)}, RENDERED)
    yield Case("off-quad", {"quad.off": _text("OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")}, RENDERED)
    yield Case("off-comments", {"c.off": _text("OFF\n# made by hand\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")},
               RENDERED)
    yield Case("off-truncated", {"cut.off": _text("OFF\n3 1 0\n0 0 0\n1 0 0\n")}, ERROR,
               r"truncated OFF: the header says 3 vertices and 1 faces, which takes at least 13 numbers, but the "
               r"file holds 6")
    yield Case("off-count-1e8", {"count.off": _text("OFF\n100000000 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")}, ERROR,
               r"the header says 100000000 vertices")
    yield Case("off-bad-magic", {"magic.off": _text("FOO\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")}, ERROR,
               r"not an OFF file: it starts with 'FOO'")
    yield Case("off-counts-not-integers", {"counts.off": _text("OFF\n3 x 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")}, ERROR,
               r"the OFF header's counts are '3 x 0'")
    yield Case("off-index-past-end", {"oor.off": _text(TRI_OFF.replace("3 0 1 2", "3 0 1 7"))}, ERROR,
               r"face index outside the range of its vertices")
    yield Case("off-negative-index", {"neg.off": _text(TRI_OFF.replace("3 0 1 2", "3 0 1 -1"))}, ERROR,
               r"face index outside the range")
    yield Case("off-nan", {"nan.off": _text(TRI_OFF.replace("1 0 0\n", "nan 0 0\n", 1))}, ERROR,
               r"NaN or Inf coordinates")
    yield Case("off-empty", {"empty.off": b""}, ERROR, r"the file is empty")
    yield Case("off-random-bytes", {"random.off": _random(500, 5)}, ERROR, r"binary data at byte")


# -- glTF / GLB ----------------------------------------------------------------------------

def _png(rgb: tuple[int, int, int] = (200, 40, 40)) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", (2, 2), rgb).save(buf, format="PNG")
    return buf.getvalue()


def gltf(*, positions: np.ndarray | None = None, indices: np.ndarray | None = None, textured: bool = False,
         ) -> tuple[dict[str, Any], bytes]:
    """A minimal valid glTF 2.0 document (one triangle, optionally textured) and its buffer."""
    pos = (V3 if positions is None else positions).astype("<f4")
    idx = (np.array([0, 1, 2]) if indices is None else indices).astype("<u4")
    uv = np.array([[0, 0], [1, 0], [0, 1]], dtype="<f4")
    blob = pos.tobytes() + idx.tobytes() + (uv.tobytes() if textured else b"")
    finite = np.nan_to_num(pos.astype(np.float64), posinf=1e30, neginf=-1e30)
    doc: dict[str, Any] = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": "tri"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": pos.nbytes},
                        {"buffer": 0, "byteOffset": pos.nbytes, "byteLength": idx.nbytes}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(pos), "type": "VEC3",
                       "min": finite.min(0).tolist(), "max": finite.max(0).tolist()},
                      {"bufferView": 1, "componentType": 5125, "count": len(idx), "type": "SCALAR"}],
    }
    if textured:
        doc["bufferViews"].append({"buffer": 0, "byteOffset": pos.nbytes + idx.nbytes, "byteLength": uv.nbytes})
        doc["accessors"].append({"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC2"})
        doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = 2
        doc["meshes"][0]["primitives"][0]["material"] = 0
        doc["materials"] = [{"name": "red", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0},
                                                                     "metallicFactor": 0.0}}]
        doc["textures"] = [{"source": 0, "sampler": 0}]
        doc["samplers"] = [{"wrapS": 33071, "wrapT": 33071}]
        doc["images"] = [{"uri": "data:image/png;base64," + base64.b64encode(_png()).decode()}]
    return doc, blob


def gltf_file(doc: dict[str, Any], blob: bytes) -> bytes:
    """``doc`` as a ``.gltf`` with its buffer embedded as a data: URI."""
    doc = json.loads(json.dumps(doc))
    if doc.get("buffers") and "uri" not in doc["buffers"][0]:
        doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    return _text(json.dumps(doc))


def glb_file(doc: dict[str, Any], blob: bytes, *, version: int = 2, length: int | None = None) -> bytes:
    """``doc`` and ``blob`` as a binary ``.glb`` (chunks padded to 4 bytes)."""
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\0") + blob
    return struct.pack("<4sII", b"glTF", version, 12 + len(body) if length is None else length) + body


def _edit(fn: Callable[[dict[str, Any]], Any], *, textured: bool = False) -> bytes:
    doc, blob = gltf(textured=textured)
    fn(doc)
    return gltf_file(doc, blob)


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    """An edit that sets ``doc[...]`` at a dotted path (``"materials.0.name"``)."""
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]

    def fn(doc: dict[str, Any]) -> None:
        target = doc
        for k in keys[:-1]:
            target = target[k]
        target[keys[-1]] = value
    return fn


def _gltf_index_cases() -> Iterator[Case]:
    """Every kind of index, out of range and of the wrong type."""
    t = {"textured": True}
    indices = [
        ("texture-index-minus-1", "materials.0.pbrMetallicRoughness.baseColorTexture.index", -1, t,
         r"materials\[0\]\.pbrMetallicRoughness\.baseColorTexture\.index = -1: not an index into textures "
         r"\(the file has 1: 0 to 0\)"),
        ("texture-index-past-end", "materials.0.pbrMetallicRoughness.baseColorTexture.index", 5, t,
         r"baseColorTexture\.index = 5: not an index into textures"),
        ("texture-index-string", "materials.0.pbrMetallicRoughness.baseColorTexture.index", "0", t,
         r"baseColorTexture\.index = \"0\": must be an integer index into textures"),
        ("texture-index-float", "materials.0.pbrMetallicRoughness.baseColorTexture.index", 0.5, t,
         r"baseColorTexture\.index = 0.5: must be an integer index"),
        ("texture-index-bool", "materials.0.pbrMetallicRoughness.baseColorTexture.index", True, t,
         r"baseColorTexture\.index = true: must be an integer index"),
        ("image-source-past-end", "textures.0.source", 3, t, r"textures\[0\]\.source = 3: not an index into images"),
        ("sampler-minus-1", "textures.0.sampler", -1, t, r"textures\[0\]\.sampler = -1: not an index into samplers"),
        ("material-past-end", "meshes.0.primitives.0.material", 4, t,
         r"meshes\[0\]\.primitives\[0\]\.material = 4: not an index into materials"),
        ("material-without-materials", "meshes.0.primitives.0.material", 0, {},
         r"material = 0: not an index into materials \(the file has none\)"),
        ("mesh-past-end", "nodes.0.mesh", 1, {}, r"nodes\[0\]\.mesh = 1: not an index into meshes"),
        ("mesh-minus-1", "nodes.0.mesh", -1, {}, r"nodes\[0\]\.mesh = -1"),
        ("accessor-past-end", "meshes.0.primitives.0.attributes.POSITION", 9, {},
         r"attributes\.POSITION = 9: not an index into accessors"),
        ("indices-minus-1", "meshes.0.primitives.0.indices", -1, {},
         r"meshes\[0\]\.primitives\[0\]\.indices = -1: not an index into accessors"),
        ("bufferview-past-end", "accessors.0.bufferView", 7, {}, r"accessors\[0\]\.bufferView = 7"),
        ("buffer-past-end", "bufferViews.1.buffer", 2, {}, r"bufferViews\[1\]\.buffer = 2: not an index into buffers"),
        ("scene-past-end", "scene", 3, {}, r"scene = 3: not an index into scenes"),
        ("scene-node-past-end", "scenes.0.nodes", [0, 4], {}, r"scenes\[0\]\.nodes\[1\] = 4"),
        ("child-past-end", "nodes.0.children", [8], {}, r"nodes\[0\]\.children\[0\] = 8: not an index into nodes"),
        ("child-is-self", "nodes.0.children", [0], {},
         r"nodes\[0\]\.children\[0\] = 0: a node cannot be its own child"),
        ("camera-past-end", "nodes.0.camera", 0, {}, r"nodes\[0\]\.camera = 0: not an index into cameras"),
        ("image-bufferview-past-end", "images.0", {"bufferView": 9, "mimeType": "image/png"}, t,
         r"images\[0\]\.bufferView = 9"),
    ]
    for name, path, value, kw, expect in indices:
        yield Case(f"gltf-{name}", {f"{name}.gltf": _edit(_set(path, value), **kw)}, ERROR, expect)

    def cycle(doc: dict[str, Any]) -> None:
        doc["nodes"] = [{"mesh": 0, "children": [1]}, {"children": [0]}]
    yield Case("gltf-node-cycle", {"cycle.gltf": _edit(cycle)}, ERROR,
               r"is already a child of|its own ancestor")

    def two_parents(doc: dict[str, Any]) -> None:
        doc["nodes"] = [{"children": [2]}, {"children": [2]}, {"mesh": 0}]
        doc["scenes"] = [{"nodes": [0, 1]}]
    yield Case("gltf-node-two-parents", {"parents.gltf": _edit(two_parents)}, ERROR,
               r"nodes\[1\]\.children\[0\] = 2: nodes\[2\] is already a child of nodes\[0\]")

    def deep_hierarchy(doc: dict[str, Any]) -> None:
        doc["nodes"] = [{"children": [k + 1]} for k in range(400)] + [{"mesh": 0}]
    yield Case("gltf-node-chain-400-deep", {"chain.gltf": _edit(deep_hierarchy)}, ERROR,
               r"nested more than 256 levels deep in the node hierarchy")


def _gltf_cases() -> Iterator[Case]:
    doc, blob = gltf()
    yield Case("gltf-triangle", {"tri.gltf": gltf_file(doc, blob)}, RENDERED)
    yield Case("glb-triangle", {"tri.glb": glb_file(doc, blob)}, RENDERED)
    tdoc, tblob = gltf(textured=True)
    yield Case("gltf-textured", {"tex.gltf": gltf_file(tdoc, tblob)}, RENDERED)
    ext = json.loads(json.dumps(doc))
    ext["buffers"][0]["uri"] = "tri.bin"
    yield Case("gltf-external-bin", {"ext.gltf": _text(json.dumps(ext)), "tri.bin": blob}, RENDERED)
    yield Case("gltf-external-bin-missing", {"nobin.gltf": _text(json.dumps(ext))}, ERROR,
               r"buffers\[0\] file 'tri.bin' not found")
    yield Case("gltf-external-bin-short", {"short.gltf": _text(json.dumps(ext)), "tri.bin": blob[:10]}, ERROR,
               r"buffers\[0\]: holds 10 bytes, but its byteLength says 48")
    yield from _gltf_index_cases()
    yield Case("gltf-accessor-past-bufferview", {"acc.gltf": _edit(_set("accessors.0.count", 1000))}, ERROR,
               r"accessors\[0\]: 1000 VEC3 elements from byte 0 \(stride 12\) need 12000 bytes, but bufferViews\[0\] "
               r"holds 36")
    yield Case("gltf-accessor-count-4e9", {"acc4e9.gltf": _edit(_set("accessors.1.count", 4_000_000_002))}, ERROR,
               r"accessors\[1\]: 4000000002 SCALAR elements")
    yield Case("gltf-accessor-offset-past", {"off.gltf": _edit(_set("accessors.1.byteOffset", 8))}, ERROR,
               r"accessors\[1\]: 3 SCALAR elements from byte 8")
    yield Case("gltf-bufferview-past-buffer", {"view.gltf": _edit(_set("bufferViews.1.byteLength", 400))}, ERROR,
               r"bufferViews\[1\]: bytes 36 to 436 lie outside buffers\[0\], which has 48 bytes")
    yield Case("gltf-stride-too-small", {"stride.gltf": _edit(_set("bufferViews.0.byteStride", 4))}, ERROR,
               r"bufferViews\[0\]\.byteStride = 4: smaller than the 12-byte elements")
    bad = gltf(indices=np.array([0, 1, 5]))
    yield Case("gltf-vertex-index-past-end", {"vidx.gltf": gltf_file(*bad)}, ERROR,
               r"meshes\[0\]\.primitives\[0\]\.indices: accessors\[1\] holds vertex index 5 \(element 2; 1 such\), "
               r"but POSITION has 3 vertices")
    yield Case("glb-vertex-index-past-end", {"vidx.glb": glb_file(*bad)}, ERROR, r"holds vertex index 5")
    four = gltf(indices=np.array([0, 1, 2, 0]))
    yield Case("gltf-indices-not-triangles", {"four.gltf": gltf_file(*four)}, ERROR,
               r"4 indices do not make whole triangles")
    yield Case("gltf-min-wrong-length", {"minlen.gltf": _edit(_set("accessors.0.type", "VEC2"))}, ERROR,
               r"accessors\[0\]\.min: must be a list of 2 numbers, got 3 of them")

    def vec2_positions(doc: dict[str, Any]) -> None:
        doc["accessors"][0].update(type="VEC2", count=4)
        del doc["accessors"][0]["min"], doc["accessors"][0]["max"]
    yield Case("gltf-position-wrong-type", {"ptype.gltf": _edit(vec2_positions)}, ERROR,
               r"attributes\.POSITION: accessors\[0\] is \"VEC2\" of componentType 5126; positions must be VEC3 float")
    yield Case("gltf-component-type-invalid", {"ctype.gltf": _edit(_set("accessors.1.componentType", 5124))}, ERROR,
               r"accessors\[1\]\.componentType = 5124: must be one of 5120, 5121, 5122, 5123, 5125, 5126")
    yield Case("gltf-indices-float", {"ifloat.gltf": _edit(_set("accessors.1.componentType", 5126))}, ERROR,
               r"indices must be SCALAR unsigned integers")
    yield Case("gltf-meshes-a-string", {"mstr.gltf": _edit(_set("meshes", "y"))}, ERROR,
               r"meshes: must be a list of objects, got \"y\"")
    yield Case("gltf-mesh-a-string", {"m0str.gltf": _edit(_set("meshes", ["y"]))}, ERROR,
               r"meshes\[0\]: must be a JSON object, got \"y\"")
    yield Case("gltf-attributes-a-list", {"attrs.gltf": _edit(_set("meshes.0.primitives.0.attributes",
                                                                   ["POSITION_0123"]))}, ERROR,
               r"meshes\[0\]\.primitives\[0\]\.attributes: must be a JSON object, got a list")
    yield Case("gltf-primitives-missing", {"noprim.gltf": _edit(_set("meshes", [{}]))}, ERROR,
               r"meshes\[0\]\.primitives: must be a list, got null")
    yield Case("gltf-asset-version-1", {"v1.gltf": _edit(_set("asset", {"version": "1.0"}))}, ERROR,
               r"asset\.version = \"1.0\": only glTF 2.0 is read")
    yield Case("gltf-matrix-strings", {"mat.gltf": _edit(_set("nodes.0.matrix", ["1"] * 16))}, ERROR,
               r"nodes\[0\]\.matrix\[0\] = \"1\": must be a finite number")
    yield Case("gltf-translation-1e20", {"far.gltf": _edit(_set("nodes.0.translation", [1e20, 0, 0]))}, ERROR,
               r"its transform places it too far out")
    yield Case("gltf-base-colour-over-1", {"bc.gltf": _edit(_set("materials", [{"pbrMetallicRoughness": {
        "baseColorFactor": [2, 0, 0, 1]}}]))}, ERROR, r"baseColorFactor\[0\] = 2: must be in \[0, 1\]")

    def camera(spec: dict[str, Any]) -> Callable[[dict[str, Any]], None]:
        def fn(doc: dict[str, Any]) -> None:
            doc["cameras"] = [{"type": "perspective", "perspective": spec}]
            doc["nodes"].append({"camera": 0, "translation": [0, 0, 3]})
            doc["scenes"][0]["nodes"].append(1)
        return fn
    yield Case("gltf-camera", {"cam.gltf": _edit(camera({"yfov": 0.8, "znear": 0.1, "zfar": 100}))}, RENDERED)
    yield Case("gltf-camera-yfov-0", {"yfov.gltf": _edit(camera({"yfov": 0, "znear": 0.1}))}, ERROR,
               r"cameras\[0\]\.perspective\.yfov = 0: must be in \(0, 3.14159\]")
    yield Case("gltf-camera-zfar-below-znear", {"zfar.gltf": _edit(camera({"yfov": 0.8, "znear": 1, "zfar": 0.5}))},
               ERROR, r"zfar \(0.5\) must be greater than znear \(1\)")
    yield Case("gltf-camera-yfov-string", {"ystr.gltf": _edit(camera({"yfov": "wide", "znear": 0.1}))}, ERROR,
               r"yfov = \"wide\": must be a finite number")
    yield Case("gltf-buffer-no-uri", {"nouri.gltf": _text(json.dumps(doc))}, ERROR,
               r"buffers\[0\]: has no uri")
    bad_uri = json.loads(json.dumps(doc))
    bad_uri["buffers"][0]["uri"] = "data:application/octet-stream;base64,@@@@"
    yield Case("gltf-bad-base64", {"b64.gltf": _text(json.dumps(bad_uri))}, ERROR,
               r"buffers\[0\]\.uri: the data: URI does not decode")
    nan = V3.copy()
    nan[1, 1] = np.nan
    yield Case("gltf-nan-position", {"nanpos.gltf": gltf_file(*gltf(positions=nan))}, ERROR, r"NaN or Inf")
    yield Case("gltf-position-1e30", {"bigpos.gltf": gltf_file(*gltf(positions=V3 * 1e30))}, ERROR,
               r"beyond \+-1e\+15")
    text = gltf_file(doc, blob).decode()
    yield Case("gltf-nan-literal", {"nanlit.gltf": _text(text.replace('"count": 3', '"count": NaN', 1))}, ERROR,
               r"line 1, column \d+: NaN is not a JSON number")
    infinity = text.replace('"byteOffset": 0', '"byteOffset": Infinity', 1)
    yield Case("gltf-infinity-literal", {"inflit.gltf": _text(infinity)}, ERROR, r"Infinity is not a JSON number")
    yield Case("gltf-1e999", {"e999.gltf": _text(text.replace('"byteOffset": 0', '"byteOffset": 1e999', 1))}, ERROR,
               r"the number 1e999 overflows a double")
    yield Case("gltf-nested-100000", {"deep.gltf": _text('{"asset": {"version": "2.0"}, "extras": ' + "[" * 100_000
                                                         + "]" * 100_000 + "}")}, ERROR,
               r"line 1, column \d+: JSON nested deeper than 256 levels")
    yield Case("gltf-duplicate-key", {"dup.gltf": _text(text.replace('"scene": 0', '"scene": 0, "scene": 0', 1))},
               ERROR, r"key 'scene' appears twice")
    yield Case("gltf-not-an-object", {"list.gltf": _text("[1, 2, 3]")}, ERROR,
               r"not a valid glTF file: the JSON holds a list, not an object")
    yield Case("gltf-syntax-error", {"syntax.gltf": _text(text[:-5])}, ERROR, r"line 1, column \d+: invalid JSON")
    yield Case("gltf-utf16", {"u16.gltf": text.encode("utf-16")}, ERROR, r"UTF-16 text")
    yield Case("gltf-random-bytes", {"random.gltf": _random(1000, 6)}, ERROR, r"binary data at byte|not UTF-8")
    yield Case("gltf-empty", {"empty.gltf": b""}, ERROR, r"the file is empty")
    glb = glb_file(doc, blob)
    yield Case("glb-truncated", {"cut.glb": glb[:-10]}, ERROR,
               r"truncated GLB: its header says \d+ bytes, the file has")
    yield Case("glb-shorter-than-header", {"short.glb": glb[:8]}, ERROR, r"truncated GLB: 8 bytes")
    yield Case("glb-bad-magic", {"magic.glb": b"gLTF" + glb[4:]}, ERROR, r"not a GLB file: it starts with b'gLTF'")
    yield Case("glb-is-text-gltf", {"text.glb": gltf_file(doc, blob)}, ERROR, r"it looks like a text glTF: rename it")
    yield Case("glb-version-1", {"v1.glb": glb_file(doc, blob, version=1)}, ERROR, r"GLB container version 1")
    json_len = struct.unpack_from("<I", glb, 12)[0]
    yield Case("glb-json-chunk-too-long", {"jlen.glb": glb[:12] + struct.pack("<I", json_len + 4000) + glb[16:]},
               ERROR, r"truncated GLB: its JSON chunk says")
    bin_at = 20 + json_len
    yield Case("glb-bin-chunk-too-long", {"blen.glb": glb[:bin_at] + struct.pack("<I", 9999) + glb[bin_at + 4:]},
               ERROR, r"truncated GLB: its BIN chunk says 9999 bytes")
    nan_doc = json.dumps(doc).replace('"count": 3', '"count": NaN', 1).encode()
    nan_doc += b" " * (-len(nan_doc) % 4)
    body = struct.pack("<I4s", len(nan_doc), b"JSON") + nan_doc + glb[bin_at:]
    yield Case("glb-nan-in-json", {"nan.glb": struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body}, ERROR,
               r"NaN is not a JSON number")
    yield Case("glb-random-bytes", {"random.glb": _random(1000, 7)}, ERROR, r"not a GLB file")
    yield Case("glb-empty", {"empty.glb": b""}, ERROR, r"the file is empty")


# -- scene files ---------------------------------------------------------------------------

SCENE = {
    "format": "rendergraph.scene", "version": 1,
    "camera": {"position": [3, 2, 4], "target": [0, 0.5, 0], "fov_y": 45, "near": 0.1, "far": 50},
    "lights": [{"type": "ambient", "intensity": 0.3}, {"type": "directional", "direction": [-1, -2, -1]}],
    "materials": [{"name": "clay", "diffuse": 0.7}],
    "objects": [{"name": "ball", "primitive": "sphere", "segments": 12, "rings": 6, "material": "clay"}],
}


def scene_json(edit: Callable[[dict[str, Any]], Any] | None = None) -> bytes:
    doc = json.loads(json.dumps(SCENE))
    if edit is not None:
        edit(doc)
    return _text(json.dumps(doc, indent=1))


def _scene_cases() -> Iterator[Case]:
    yield Case("scene-valid", {"ok.json": scene_json()}, RENDERED)
    text = scene_json().decode()
    line = text.count("\n", 0, text.index('"fov_y"')) + 1
    for literal, expect in (("NaN", "NaN is not a JSON number"), ("Infinity", "Infinity is not a JSON number"),
                            ("-Infinity", "-Infinity is not a JSON number"),
                            ("1e999", "the number 1e999 overflows a double"),
                            ("1" * 400, r"the number 1111.*overflows a double")):
        name = {"NaN": "nan", "Infinity": "inf", "-Infinity": "neginf", "1e999": "e999"}.get(literal, "digits400")
        yield Case(f"scene-fov-{name}", {f"{name}.json": _text(text.replace('"fov_y": 45', f'"fov_y": {literal}'))},
                   ERROR, rf"line {line}, column \d+: {expect}")
    yield Case("scene-nested-100000", {"deep.json": _text('{"format": "rendergraph.scene", "version": 1, "name": '
                                                          + "[" * 100_000 + "]" * 100_000 + "}")}, ERROR,
               r"JSON nested deeper than 256 levels")
    yield Case("scene-nested-300-in-a-string-is-fine", {"str.json": scene_json(_set("name", "[" * 300))}, RENDERED)
    yield Case("scene-duplicate-key", {"dup.json": _text(text.replace('"fov_y": 45', '"fov_y": 45, "fov_y": 30'))},
               ERROR, r"key 'fov_y' appears twice")
    yield Case("scene-list", {"list.json": _text("[]")}, ERROR, r"a scene file must hold a JSON object, got a list")
    yield Case("scene-utf16", {"u16.json": text.encode("utf-16")}, ERROR, r"UTF-16 text.*scene files are read as UTF-8")
    yield Case("scene-utf16-no-bom", {"u16le.json": text.encode("utf-16-le")}, ERROR, r"UTF-16 text \(every other byte")
    yield Case("scene-utf8-bom", {"bom.json": b"\xef\xbb\xbf" + _text(text)}, RENDERED)
    yield Case("scene-empty", {"empty.json": b""}, ERROR, r"line 1, column 1: invalid JSON")
    wrong_types = [
        ("camera-string", "camera", "front", r"camera: must be a JSON object, got a string"),
        ("position-strings", "camera.position", ["1", "2", "3"], r"camera\.position\[0\]: must be a finite number"),
        ("position-two", "camera.position", [1, 2], r"camera\.position: must be a list of 3 numbers"),
        ("fov-string", "camera.fov_y", "wide", r"camera\.fov_y: must be a finite number, got \"wide\""),
        ("fov-180", "camera.fov_y", 180, r"camera\.fov_y: must be in \(0, 180\)"),
        ("resolution-zero", "camera.resolution", [0, 0], r"camera\.resolution\[0\]: must be in \[1, 16384\]"),
        ("resolution-float", "camera.resolution", [8.5, 8], r"camera\.resolution\[0\]: must be an integer"),
        ("resolution-bool", "camera.resolution", [True, 8], r"must be an integer, got true"),
        ("lights-object", "lights", {}, r"lights: must be a list of light objects"),
        ("materials-string", "materials", "clay", r"materials: must be a list of material objects"),
        ("objects-null-entry", "objects", [None], r"objects\[0\]: must be a JSON object, got null"),
        ("material-unknown-key", "materials.0.difuse", 0.5, r"unknown key 'difuse'.*did you mean 'diffuse'"),
        ("material-negative-colour", "materials.0.diffuse", -1, r"must be in \[0, inf\)"),
        ("material-shininess-zero", "materials.0.shininess", 0, r"shininess: must be in \(0, inf\)"),
        ("unknown-top-key", "extra", 1, r"unknown key 'extra'"),
        ("version-2", "version", 2, r"scene format version 2 is not supported"),
        ("format-graph", "format", "rendergraph.graph", r"this is a graph file"),
        ("primitive-unknown", "objects.0.primitive", "spere", r"unknown primitive \"spere\".*did you mean 'sphere'"),
        ("primitive-param-string", "objects.0.segments", "many", r"segments: must be an integer"),
        ("sphere-33M-triangles", "objects.0", {"primitive": "sphere", "segments": 4096, "rings": 4096},
         r"would have 33,554,432 triangles, more than the 4,194,304"),
        ("plane-33M-triangles", "objects.0", {"primitive": "plane", "subdivisions": 4096},
         r"would have 33,554,432 triangles"),
        ("mesh-missing", "objects.0", {"mesh": "gone.obj"}, r"objects\[0\]\.mesh: mesh file 'gone.obj' not found"),
        ("mesh-and-primitive", "objects.0.mesh", "x.obj", r"give exactly one of 'mesh'"),
        ("material-undefined", "objects.0.material", "gold", r"material 'gold' is not defined"),
    ]
    for name, path, value, expect in wrong_types:
        yield Case(f"scene-{name}", {f"{name}.json": scene_json(_set(path, value))}, ERROR, expect)
    limits = [
        ("camera-at-1e200", "camera.position", [1e200, 0, 0],
         r"camera position \[1e\+200, 0.0, 0.0\] is beyond \+-1e\+17"),
        ("target-at-1e18", "camera.target", [0, 1e18, 0], r"camera target .* is beyond \+-1e\+17"),
        ("far-1e308", "camera.far", 1e308, r"camera far 1e\+308 is beyond 1e\+17"),
        ("near-1e-40", "camera.near", 1e-40, r"camera near 1e-40 is below 1e-30"),
        ("near-equals-far", "camera.near", 50, r"near \(50\) must be less than far \(50\)"),
        ("scale-zero-axis", "objects.0.transform", {"scale": [1, 0, 1]}, r"transform: is singular"),
        ("scale-1e-13-axis", "objects.0.transform", {"scale": [1, 1e-13, 1]},
         r"transform: is singular: it flattens the object"),
        ("scale-1e20", "objects.0.transform", {"scale": 1e20}, r"its transform places it too far out"),
        ("translate-1e16", "objects.0.transform", {"translate": [1e16, 0, 0]}, r"too far out"),
        ("matrix-not-affine", "objects.0.transform", {"matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0],
                                                                 [1, 0, 0, 1]]}, r"must be affine"),
        ("matrix-strings", "objects.0.transform", {"matrix": [["1"] * 4] * 4}, r"matrix\[0\]\[0\]: must be a finite"),
    ]
    for name, path, value, expect in limits:
        yield Case(f"scene-{name}", {f"{name}.json": scene_json(_set(path, value))}, ERROR, expect)

    def framed(scale: float) -> Callable[[dict[str, Any]], None]:
        def fn(doc: dict[str, Any]) -> None:
            del doc["camera"]
            doc["objects"][0]["transform"] = {"scale": scale}
        return fn
    # The ranges hold at their ends: scales the old determinant test refused render.
    for scale in (1e-5, 1e-6, 1e-20, 1e14):
        yield Case(f"scene-framed-scale-{scale:g}", {f"s{scale:g}.json": scene_json(framed(scale))}, RENDERED)
    yield Case("scene-framed-scale-1e-35", {"tiny.json": scene_json(framed(1e-35))}, ERROR,
               r"the scene is only 3.46e-35 across, smaller than 1e-30")
    yield Case("scene-non-uniform-scale-1e6-to-1e-5", {"squash.json": scene_json(_set(
        "objects.0.transform", {"scale": [1e6, 1e-5, 1]}))}, RENDERED)
    yield Case("scene-mesh-bad-file-named", {"withbad.json": scene_json(_set("objects.0", {"mesh": "bad.obj"})),
                                             "bad.obj": TRI_OBJ.encode("utf-16")}, ERROR, r"bad\.obj: UTF-16 text",
               names="bad.obj")


# -- graph files, --set and --exposure -----------------------------------------------------

def graph_json(edit: Callable[[dict[str, Any]], Any] | None = None) -> bytes:
    doc = json.loads(json.dumps(TINY_GRAPH))
    if edit is not None:
        edit(doc)
    return _text(json.dumps(doc, indent=1))


def _graph_cases() -> Iterator[Case]:
    g = "graph"
    yield Case("graph-valid", {"ok.json": graph_json()}, RENDERED, kind=g)
    text = graph_json().decode()
    for literal, expect in (("NaN", "NaN is not a JSON number"), ("Infinity", "Infinity is not a JSON number"),
                            ("-Infinity", "-Infinity is not a JSON number"),
                            ("1e999", "the number 1e999 overflows a double"),
                            ("-1e999", "the number -1e999 overflows a double")):
        name = literal.lower().replace("-", "neg")
        yield Case(f"graph-param-{name}", {f"{name}.json": _text(text.replace('"width": 8', f'"width": {literal}'))},
                   ERROR, rf"line \d+, column \d+: {expect}", kind=g)
    yield Case("graph-nested-100000", {"deep.json": _text(text.replace('"width": 8', '"width": ' + "[" * 100_000
                                                                       + "]" * 100_000))},
               ERROR, r"JSON nested deeper than 256 levels", kind=g)
    yield Case("graph-param-nested-200", {"deep200.json": _text(text.replace('"width": 8', '"width": ' + "[" * 200
                                                                            + "]" * 200))},
               ERROR, r"parameter 'width' \(int, \[0, 16384\]\) expected int, got list \[\[\[\[.{30,60};", kind=g)
    wrong = [
        ("list", None, [], r"a graph file must hold a JSON object, got list"),
        ("nodes-dict", "nodes", {}, r"'nodes' must be a list of node objects"),
        ("node-string", "nodes.0", "scene", r"nodes\[0\] must be an object, got str"),
        ("params-list", "nodes.0.params", [8], r"'params' must be an object, got list"),
        ("inputs-list", "nodes.1.inputs", ["scene.scene"], r"'inputs' must be an object"),
        ("input-not-a-ref", "nodes.1.inputs.scene", 5, r"not of the form \"node.port\""),
        ("id-with-dot", "nodes.0.id", "a.b", r"node id 'a.b' is not valid"),
        ("id-number", "nodes.0.id", 7, r"node id 7 is not valid"),
        ("pass-number", "nodes.0.pass", 1, r"has no 'pass' \(or it is not a string\)"),
        ("unknown-pass", "nodes.3.pass", "tonemapp", r"did you mean 'tonemap'"),
        ("unknown-top-key", "extra", 1, r"unknown key 'extra' in the graph"),
        ("unknown-node-key", "nodes.0.param", {}, r"unknown key 'param' in nodes\[0\].*did you mean 'params'"),
        ("outputs-string", "outputs", "tm.image", r"'outputs' must be a list"),
        ("outputs-number", "outputs", [1], r"requested output 1 is not of the form"),
        ("version-string", "version", "1", r"graph format version '1' is not supported"),
        ("param-string-for-int", "nodes.0.params.width", "8", r"parameter 'width' \(int, \[0, 16384\]\) expected int"),
        ("param-out-of-range", "nodes.0.params.width", 20000, r"must be <= 16384, got 20000"),
        ("param-unknown", "nodes.0.params.widht", 8, r"unknown parameter 'widht'.*did you mean 'width'"),
        ("param-exposure-past-range", "nodes.3.params", {"exposure": 1e308}, r"must be <= 20.0, got 1e\+308"),
        ("param-int-beyond-int64", "nodes.0.params.width", 10 ** 30, r"must fit in a 64-bit integer|<= 16384"),
    ]
    for name, path, value, expect in wrong:
        data = _text(json.dumps(value)) if path is None else graph_json(_set(path, value))
        yield Case(f"graph-{name}", {f"{name}.json": data}, ERROR, expect, kind=g)
    yield Case("graph-utf16", {"u16.json": text.encode("utf-16")}, ERROR,
               r"UTF-16 text \(it starts with a UTF-16 byte-order mark\); graph files are read as UTF-8", kind=g)
    yield Case("graph-utf8-bom", {"bom.json": b"\xef\xbb\xbf" + _text(text)}, RENDERED, kind=g)
    latin1 = text.replace('"tiny"', '"caf\u00e9"').encode("latin-1")
    yield Case("graph-latin1", {"latin1.json": latin1},
               ERROR, r"not UTF-8 text: byte 0xe9", kind=g)
    yield Case("graph-binary", {"bin.json": _random(300, 8)}, ERROR, r"not a text graph file: binary data at byte",
               kind=g)
    yield Case("graph-empty", {"empty.json": b""}, ERROR, r"line 1, column 1: invalid JSON", kind=g)

    sets = [
        ("nan", "scene.width=NaN", r"--set scene.width=NaN: NaN is not a JSON number"),
        ("inf", "lit.background=[Infinity, 0, 0]", r"Infinity is not a JSON number"),
        ("neg-inf", "tm.exposure=-Infinity", r"-Infinity is not a JSON number"),
        ("1e999", "tm.exposure=1e999", r"the number 1e999 overflows a double"),
        ("deep", "tm.exposure=" + "[" * 5000, r"nests deeper than 256 levels"),
        ("out-of-range", "tm.exposure=21", r"parameter 'exposure' \(float, \[-20.0, 20.0\]\) must be <= 20.0"),
        ("string-for-float", "tm.exposure=bright", r"expected float, got str 'bright'"),
        ("int64", "scene.width=99999999999999999999", r"must fit in a 64-bit integer"),
        ("unknown-node", "tmm.exposure=1", r"no node 'tmm'.*did you mean 'tm'"),
        ("unknown-param", "tm.exposur=1", r"unknown parameter 'exposur'.*did you mean 'exposure'"),
        ("no-equals", "tm.exposure", r"--set 'tm.exposure' is not of the form NODE.PARAM=VALUE"),
        ("colour-1e7", "lit.background=[1e7, 0, 0]", r"must be <= 1000000.0"),
    ]
    for name, value, expect in sets:
        # A bad value is about the option, not the file: the message names the --set (or the
        # graph, for a node or parameter it lacks).
        named = f"set-{name}.json" if name in ("unknown-node", "unknown-param", "out-of-range", "string-for-float",
                                               "int64", "colour-1e7") else "--set"
        yield Case(f"set-{name}", {f"set-{name}.json": graph_json()}, ERROR, expect, kind=g, args=("--set", value),
                   names=named)
    yield Case("set-valid", {"set-ok.json": graph_json()}, RENDERED, kind=g, args=("--set", "tm.exposure=1.5"))
    for value in ("nan", "inf", "-inf", "1e308", "-1e308", "21", "bright"):
        yield Case(f"exposure-{value}", {f"exp-{value}.json": graph_json()}, ERROR,
                   r"argument --exposure: .*(outside \[-20, 20\]|is not a number of stops)", kind=g,
                   args=(f"--exposure={value}",), names="--exposure")
    for value in ("-20", "0", "20"):
        yield Case(f"exposure-{value}", {f"exp-{value}.json": graph_json()}, RENDERED, kind=g,
                   args=(f"--exposure={value}",))


def _strict_scene(mesh: str) -> bytes:
    """A scene file of one mesh that makes a missing texture or MTL library an error."""
    return _text(json.dumps({"format": "rendergraph.scene", "version": 1, "missing_textures": "error",
                             "lights": "default", "objects": [{"mesh": mesh}]}))


def _random(n: int, seed: int) -> bytes:
    return np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes()


def all_cases() -> list[Case]:
    """Every case, ids unique."""
    cases = [*_obj_cases(), *_stl_cases(), *_ply_cases(), *_off_cases(), *_gltf_cases(), *_scene_cases(),
             *_graph_cases()]
    ids = [c.id for c in cases]
    dup = {i for i in ids if ids.count(i) > 1}
    assert not dup, f"duplicate case ids: {sorted(dup)}"
    return cases
