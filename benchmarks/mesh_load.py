"""What checking a mesh file's bytes costs next to parsing it with trimesh.

Writes a UV sphere of about N triangles as OBJ (v/vn/f, no vt: the slowest case for the checks,
which scan the whole text when a statement is absent), binary STL and GLB, then times
``read_mesh_file`` and, within it, the byte checks (``sniff_mesh``, the OBJ reference checks,
the glTF document and data checks) and trimesh's parse. Prints JSON (median of --repeat runs).

    python benchmarks/mesh_load.py [--triangles 250000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import struct
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return round(statistics.median(times) * 1e3, 1)


def write_meshes(folder: Path, triangles: int) -> dict[str, Path]:
    from rendergraph.scene.primitives import sphere

    segments = int(math.sqrt(triangles))
    m = sphere(1.0, segments=segments, rings=max(2, triangles // (2 * segments)))
    obj = folder / "sphere.obj"
    with open(obj, "w") as fh:
        fh.writelines(f"v {x:.8f} {y:.8f} {z:.8f}\n" for x, y, z in m.positions)
        fh.writelines(f"vn {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in m.normals)
        fh.writelines(f"f {a}//{a} {b}//{b} {c}//{c}\n" for a, b, c in m.faces + 1)
    rec = np.zeros(len(m.faces), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = m.positions[m.faces]
    stl = folder / "sphere.stl"
    stl.write_bytes(b"\0" * 80 + struct.pack("<I", len(m.faces)) + rec.tobytes())
    pos, idx = m.positions.astype("<f4"), m.faces.astype("<u4").ravel()
    blob = pos.tobytes() + idx.tobytes()
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
           "buffers": [{"byteLength": len(blob)}],
           "bufferViews": [{"buffer": 0, "byteLength": pos.nbytes}, {"buffer": 0, "byteOffset": pos.nbytes,
                                                                      "byteLength": idx.nbytes}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(pos), "type": "VEC3",
                          "min": pos.min(0).tolist(), "max": pos.max(0).tolist()},
                         {"bufferView": 1, "componentType": 5125, "count": len(idx), "type": "SCALAR"}]}
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\0") + blob
    glb = folder / "sphere.glb"
    glb.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    return {"obj": obj, "stl": stl, "glb": glb}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--triangles", type=int, default=250_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    from rendergraph.scene import meshfile
    from rendergraph.scene.gltfcheck import check_data
    from rendergraph.scene.gltfdoc import read_gltf_json, split_glb
    from rendergraph.scene.sniff import sniff_mesh

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for fmt, path in write_meshes(Path(tmp), args.triangles).items():
            data = path.read_bytes()
            sniffed = sniff_mesh(data, fmt, str(path))
            checks = {"sniff_ms": _median_ms(lambda: sniff_mesh(data, fmt, str(path)), args.repeat)}
            if fmt == "obj":
                checks["obj_references_ms"] = _median_ms(
                    lambda: meshfile._check_obj_references(sniffed.text, str(path), []), args.repeat)
            if fmt == "glb":
                doc = read_gltf_json(path)
                checks["gltf_document_ms"] = _median_ms(lambda: read_gltf_json(path), args.repeat)
                checks["gltf_data_ms"] = _median_ms(
                    lambda: check_data(doc, path, str(path), split_glb(data, str(path))[1]), args.repeat)
            out[fmt] = {"bytes": len(data), **checks,
                        "trimesh_ms": _median_ms(lambda: meshfile._trimesh_scene(sniffed.data, path, fmt, str(path),
                                                                                 sniffed.text), args.repeat),
                        "read_mesh_file_ms": _median_ms(lambda: meshfile.read_mesh_file(path), args.repeat)}
    json.dump(out, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
