"""Real meshes (the shared bunny and teapot) as users bring them, and damaged the ways files get damaged.

Skipped when ``shared/data/meshes`` is not beside the checkout (it is not shipped).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rendergraph.scene.meshfile import read_mesh_file

from .conftest import check_outcome, run_cli
from .corpus import ERROR, RENDERED, REPAIRED, Case, _ply, _stl

ROOT = Path(__file__).resolve().parents[2]
CANDIDATES = [ROOT.parent / "shared" / "data" / "meshes", ROOT.parent.parent / "shared" / "data" / "meshes"]
SHARED = next((p for p in CANDIDATES if (p / "bunny.obj").is_file()), None)
pytestmark = pytest.mark.skipif(SHARED is None, reason="shared/data/meshes is not present")


def _cases() -> list[Case]:
    if SHARED is None:
        return []
    bunny = (SHARED / "bunny.obj").read_bytes()
    teapot = (SHARED / "teapot.obj").read_bytes()
    mesh = read_mesh_file(SHARED / "bunny.obj").parts[0]
    triangles = mesh.positions[mesh.faces]
    cut = bunny.rindex(b"\nf ", 0, len(bunny) * 4 // 5) + 6  # mid-way through a face line's first index
    return [
        Case("bunny", {"bunny.obj": bunny}, RENDERED),
        Case("bunny-crlf", {"bunny.obj": bunny.replace(b"\n", b"\r\n")}, RENDERED),
        Case("teapot-known-repairs", {"teapot.obj": teapot}, REPAIRED,
             r"mesh 'teapot': replaced 4 normals facing against their triangles; turned round 8 triangles"),
        Case("bunny-utf16", {"bunny.obj": bunny.decode().encode("utf-16")}, ERROR, r"UTF-16 text"),
        Case("bunny-nul-byte", {"bunny.obj": bunny[:5000] + b"\0" + bunny[5000:]}, ERROR,
             r"binary data at byte 5000"),
        Case("bunny-cut-mid-line", {"bunny.obj": bunny[:cut]}, REPAIRED,
             r"bunny.obj: the last line \(line \d+, 'f \d+/?'\) is incomplete, as if the file were cut short: "
             r"ignored it"),
        Case("bunny-binary-stl", {"bunny.stl": _stl(triangles)}, RENDERED),
        Case("bunny-binary-stl-truncated", {"bunny.stl": _stl(triangles)[:-1000]}, ERROR,
             rf"its header says {len(triangles)} triangles"),
        Case("bunny-binary-ply", {"bunny.ply": _ply("binary_little_endian", mesh.positions, mesh.faces)}, RENDERED),
        Case("bunny-ply-count-inflated", {"bunny.ply": _ply("binary_little_endian", mesh.positions, mesh.faces,
                                                            n_faces=len(mesh.faces) * 1000)}, ERROR,
             r"truncated binary PLY"),
        Case("bunny-1e20-units", {"bunny.obj": _scaled(bunny, 1e20)}, ERROR, r"coordinates beyond \+-1e\+15"),
    ]


def _scaled(obj: bytes, factor: float) -> bytes:
    lines = []
    for line in obj.decode().splitlines():
        if line.startswith("v "):
            xyz = np.array(line.split()[1:4], dtype=float) * factor
            line = "v " + " ".join(f"{c:.9g}" for c in xyz)
        lines.append(line)
    return ("\n".join(lines) + "\n").encode()


CASES = _cases()


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_shared_mesh_case(case: Case, tmp_path: Path, tiny_graph: Path) -> None:
    path = case.write(tmp_path / "in")
    image = tmp_path / "out.png"
    check_outcome(case, run_cli("run", tiny_graph, "--scene", path, "-o", image, "--set", "scene.width=24",
                                "--set", "scene.height=24"), image)
