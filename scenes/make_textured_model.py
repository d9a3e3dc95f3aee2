"""Generate ``rendergraph/looks/scenes/textured/``: a small glTF 2.0 model with base-colour textures and normal maps.

Everything is procedural (no third-party assets), so the output may be redistributed freely:

* ``brick`` -- a 1.6 x 1.6 x 1.6 box whose faces show a running-bond brick wall: per-brick
  colour variation in ``brick_basecolor.png`` (sRGB) and the bricks' bevelled edges and
  recessed mortar in ``brick_normal.png`` (tangent space, OpenGL convention: green = +v).
* ``tiles`` -- a UV sphere with a two-tone checker in ``tiles_basecolor.png`` and a
  hemispherical dimple in every square in ``tiles_normal.png`` (normal scale 1.0).

Normal maps are derived from analytic height fields with
:func:`rendergraph.scene.textures.height_to_normal_map`, so each one matches its colour map.  The
glTF JSON, its ``.bin`` buffer (positions, normals, uv, indices) and the PNGs are written
directly, no exporter needed.  Deterministic: running it again gives identical bytes.

    python scenes/make_textured_model.py            # writes rendergraph/looks/scenes/textured/
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rendergraph.imageio import linear_to_srgb  # noqa: E402
from rendergraph.scene.textures import height_to_normal_map  # noqa: E402

OUT = ROOT / "rendergraph" / "looks" / "scenes" / "textured"  # package data: the textured look reads it
SIZE = 256  # texels per side of the brick maps
TILE_SIZE = 128


def _png(path: Path, rgb01: np.ndarray) -> None:
    Image.fromarray(np.clip(np.round(rgb01 * 255.0), 0, 255).astype(np.uint8), "RGB").save(path, optimize=True)


def brick_maps(size: int = SIZE, rows: int = 8, cols: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """``(base_linear, height)``: running-bond bricks; the map tiles seamlessly."""
    rng = np.random.default_rng(580)
    y, x = np.mgrid[0:size, 0:size] + 0.5
    row = np.floor(y / size * rows).astype(int)
    xs = x / size * cols + 0.5 * (row % 2)  # every other row shifted by half a brick
    col = np.floor(xs).astype(int) % cols
    fy = (y / size * rows) % 1.0
    fx = xs % 1.0
    # Distance (in brick-height units) to the nearest mortar line, for the bevel profile.
    edge = np.minimum(np.minimum(fy, 1.0 - fy), np.minimum(fx, 1.0 - fx) * rows / cols)
    mortar = 0.06
    bevel = 0.10
    height = np.clip((edge - mortar) / bevel, 0.0, 1.0)
    height = height * height * (3.0 - 2.0 * height)  # smooth bevel
    tint = rng.uniform(0.75, 1.15, size=(rows, cols))[row, col]
    brick = np.array([0.42, 0.13, 0.07]) * tint[..., None]
    grain = 0.04 * np.sin(x * 0.9 + 3.0 * np.sin(y * 0.23)) * np.sin(y * 1.7)
    brick = brick * (1.0 + grain[..., None])
    mortar_rgb = np.array([0.55, 0.52, 0.47])
    on_brick = (edge > mortar)[..., None]
    base = np.where(on_brick, brick, mortar_rgb)
    return np.clip(base, 0.0, 1.0), height


def tile_maps(size: int = TILE_SIZE, n: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """``(base_linear, height)``: an n x n checker with a round dimple in each square."""
    y, x = np.mgrid[0:size, 0:size] + 0.5
    cx, cy = (x / size * n) % 1.0 - 0.5, (y / size * n) % 1.0 - 0.5
    checker = (np.floor(x / size * n) + np.floor(y / size * n)) % 2
    base = np.where(checker[..., None] > 0, np.array([0.70, 0.62, 0.25]), np.array([0.10, 0.25, 0.45]))
    r2 = (cx * cx + cy * cy) / 0.35 ** 2
    dimple = -np.sqrt(np.clip(1.0 - r2, 0.0, 1.0))  # a hemispherical cup of radius 0.35 squares
    return base, dimple


def box(half: float = 0.8, repeat: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """24 vertices (4 per face, flat normals), uv 0..repeat per face, counter-clockwise triangles."""
    pos, nrm, uv, idx = [], [], [], []
    axes = [(0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)]
    for axis, sign in axes:
        n = np.zeros(3)
        n[axis] = sign
        # (tangent, bitangent) chosen so that tangent x bitangent = normal (uv counter-clockwise).
        t = np.zeros(3)
        t[(axis + 1) % 3] = 1.0
        b = np.cross(n, t)
        base = len(pos)
        for u, v in ((0, 0), (1, 0), (1, 1), (0, 1)):
            pos.append(half * (n + (2 * u - 1) * t + (2 * v - 1) * b))
            nrm.append(n)
            uv.append((u * repeat, v * repeat))
        idx += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.array(pos), np.array(nrm), np.array(uv), np.array(idx)


def uv_sphere(radius: float = 0.75, segments: int = 48, rings: int = 24, repeat: tuple[float, float] = (4.0, 2.0)
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A UV sphere with a duplicated seam column, u around +Y (counter-clockwise from above), v up."""
    phi = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    theta = np.linspace(0.0, np.pi, rings + 1)  # from the north pole
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    n = np.stack([np.sin(th) * np.sin(ph), np.cos(th), np.sin(th) * np.cos(ph)], -1).reshape(-1, 3)
    uv = np.stack([ph / (2 * np.pi) * repeat[0], (1.0 - th / np.pi) * repeat[1]], -1).reshape(-1, 2)
    faces = []
    w = segments + 1
    for r in range(rings):
        for s in range(segments):
            a, b, c, d = r * w + s, r * w + s + 1, (r + 1) * w + s + 1, (r + 1) * w + s
            if r != 0:
                faces.append((a, d, b))
            if r != rings - 1:
                faces.append((b, d, c))
    return n * radius, n, uv, np.array(faces)


class _Buffer:
    """Accumulates the binary buffer, its bufferViews and accessors."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(self, array: np.ndarray, *, kind: str, target: int, minmax: bool = False) -> int:
        comp = {np.dtype(np.float32): 5126, np.dtype(np.uint16): 5123, np.dtype(np.uint32): 5125}[array.dtype]
        while len(self.data) % 4:
            self.data.append(0)
        blob = np.ascontiguousarray(array).tobytes()
        self.views.append({"buffer": 0, "byteOffset": len(self.data), "byteLength": len(blob), "target": target})
        self.data += blob
        acc = {"bufferView": len(self.views) - 1, "componentType": comp, "count": int(array.shape[0]), "type": kind}
        if minmax:
            acc["min"] = array.min(axis=0).astype(float).tolist()
            acc["max"] = array.max(axis=0).astype(float).tolist()
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def mesh(self, name: str, pos: np.ndarray, nrm: np.ndarray, uv: np.ndarray, faces: np.ndarray,
             material: int) -> dict:
        gl_uv = np.stack([uv[:, 0], 1.0 - uv[:, 1]], -1)  # glTF's uv origin is the top-left corner
        attrs = {
            "POSITION": self.add(pos.astype(np.float32), kind="VEC3", target=34962, minmax=True),
            "NORMAL": self.add(nrm.astype(np.float32), kind="VEC3", target=34962),
            "TEXCOORD_0": self.add(gl_uv.astype(np.float32), kind="VEC2", target=34962),
        }
        indices = self.add(faces.reshape(-1).astype(np.uint16), kind="SCALAR", target=34963)
        return {"name": name, "primitives": [{"attributes": attrs, "indices": indices, "material": material}]}


def main(out: Path = OUT) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    brick_base, brick_height = brick_maps()
    tile_base, tile_height = tile_maps()
    images = {
        "brick_basecolor.png": linear_to_srgb(brick_base),
        "brick_normal.png": height_to_normal_map(brick_height * 2.5),
        "tiles_basecolor.png": linear_to_srgb(tile_base),
        "tiles_normal.png": height_to_normal_map(tile_height * 6.0),
    }
    for name, img in images.items():
        _png(out / name, img)

    buf = _Buffer()
    meshes = [buf.mesh("brick_box", *box(), material=0), buf.mesh("tiled_ball", *uv_sphere(), material=1)]
    while len(buf.data) % 4:
        buf.data.append(0)
    (out / "textured.bin").write_bytes(bytes(buf.data))
    doc = {
        "asset": {"version": "2.0", "generator": "rendergraph scenes/make_textured_model.py",
                  "copyright": "generated procedurally; no rights reserved (CC0)"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"name": "brick_box", "mesh": 0, "translation": [-1.0, 0.8, 0.0], "rotation": [0.0, 0.2588190, 0.0,
                                                                                           0.9659258]},
            {"name": "tiled_ball", "mesh": 1, "translation": [1.1, 0.75, 0.3]},
        ],
        "meshes": meshes,
        "materials": [
            {"name": "brick", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0,
                                                       "roughnessFactor": 0.8},
             "normalTexture": {"index": 1, "scale": 1.0}},
            {"name": "tiles", "pbrMetallicRoughness": {"baseColorTexture": {"index": 2}, "metallicFactor": 0.0,
                                                       "roughnessFactor": 0.45},
             "normalTexture": {"index": 3, "scale": 1.0}},
        ],
        "textures": [{"sampler": 0, "source": i} for i in range(4)],
        "samplers": [{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}],
        "images": [{"uri": name} for name in images],
        "buffers": [{"uri": "textured.bin", "byteLength": len(buf.data)}],
        "bufferViews": buf.views,
        "accessors": buf.accessors,
    }
    (out / "textured.gltf").write_text(json.dumps(doc, indent=1) + "\n")
    written = [out / "textured.gltf", out / "textured.bin", *(out / n for n in images)]
    return written


if __name__ == "__main__":
    files = main()
    total = sum(f.stat().st_size for f in files)
    for f in files:
        print(f"{f.relative_to(ROOT)}  {f.stat().st_size / 1024:.1f} KiB")
    print(f"total {total / 1024:.1f} KiB")
