"""Finding the files a model file names (an OBJ's ``mtllib``, an MTL's ``map_Kd``) the way
they are really written.

Model files travel between machines: an MTL exported on Windows says ``map_Kd .\\tex.jpg`` or
``map_Kd C:\\Users\\me\\model\\tex.jpg``, one made on a case-insensitive file system says
``Tex.JPG`` for ``tex.jpg``.  Blender, MeshLab and trimesh find those files when they are
there; :func:`find_file` does too, by these rules, in order, stopping at the first file that
exists:

1. the name as written, relative to the referring file's folder (or absolute);
2. backslashes read as folder separators, a leading ``./`` and a drive letter dropped: the
   relative path under the folder;
3. the last component alone, in the folder (an absolute path from another machine, a
   texture folder flattened when the model was copied).

Each relative candidate that does not exist as spelled is matched case-insensitively, one
component at a time, when exactly one entry of the folder matches.  Nothing is searched
beyond the folder and the path written, so a name never resolves to an unrelated file
elsewhere on the disk.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

__all__ = ["find_file", "normalise_reference"]

_DRIVE = re.compile(r"^[A-Za-z]:(?=/|$)")


def normalise_reference(written: str) -> str:
    """``written`` with backslashes as ``/``, surrounding quotes and a drive letter removed, and
    ``./`` components dropped (``.\\tex\\a.png`` -> ``tex/a.png``; ``C:\\m\\a.png`` -> ``/m/a.png``)."""
    text = written.strip().strip('"').strip("'").replace("\\", "/")
    text = _DRIVE.sub("", text)
    parts = [p for p in text.split("/") if p not in ("", ".")]
    return ("/" if text.startswith("/") else "") + "/".join(parts)


def _case_insensitive(base: Path, parts: list[str]) -> Path | None:
    """``base / parts...`` where each component may differ in case from the one on disk
    (taken only when exactly one entry of its folder matches)."""
    current = base
    for part in parts:
        if part == "..":
            current = current.parent
            continue
        exact = current / part
        if exact.exists():
            current = exact
            continue
        try:
            names = os.listdir(current)
        except OSError:
            return None
        matches = [n for n in names if n.lower() == part.lower()]
        if len(matches) != 1:
            return None
        current = current / matches[0]
    return current if current.is_file() else None


def find_file(base: Path, written: str) -> Path | None:
    """The file that ``written`` (as a model file spells it) names, relative to folder ``base``;
    ``None`` when none of the module's rules finds one."""
    text = written.strip()
    if not text:
        return None
    as_written = Path(text).expanduser()
    as_written = as_written if as_written.is_absolute() else base / as_written
    if as_written.is_file():
        return as_written
    norm = normalise_reference(text)
    parts = [p for p in norm.split("/") if p]
    if not parts:
        return None
    candidates = [] if norm.startswith("/") else [parts]
    if len(parts) > 1 or norm.startswith("/"):
        candidates.append(parts[-1:])
    for cand in candidates:
        found = _case_insensitive(base, cand)
        if found is not None:
            return found
    return None
