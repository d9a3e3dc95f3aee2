"""What textures and normal maps cost in the G-buffer.

Cases (each the median of ``--repeat`` runs after a warm-up, phong's inputs requested):

* ``teapot`` -- ``builtin:teapot``, untextured: the default path, which must not pay anything;
* ``textured`` / ``textured_flat`` -- ``rendergraph/looks/scenes/textured.json`` with and without its textures;
* the pieces of the textured path on ``textured``: uv footprint, one trilinear sample pass,
  tangent frames with the normal map, and the one-off MikkTSpace tangents of the scene.

Prints JSON.

    python benchmarks/textures.py [--size 512] [--repeat 9]
"""

from __future__ import annotations

import argparse
import json
import time

from common import ROOT, machine, median_ms

PHONG_INPUTS = ("position", "normal", "albedo", "ambient", "specular", "shininess", "mask")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeat", type=int, default=9)
    args = ap.parse_args()

    import numpy as np

    from rendergraph.render.gbuffer import render_gbuffer
    from rendergraph.render.raster import rasterize
    from rendergraph.render.normal_map import tangent_frames
    from rendergraph.render.texture import sample, texture_lod, uv_footprint
    from rendergraph.render.transforms import transform_points
    from rendergraph.scene import Material, Scene, load_scene
    from rendergraph.scene.tangents import compute_tangents

    size, rep = args.size, args.repeat
    out: dict = {"machine": machine(), "size": size}

    teapot = load_scene("builtin:teapot").with_resolution(size, size)
    render_gbuffer(teapot, outputs=PHONG_INPUTS)
    out["teapot_gbuffer_ms"] = round(median_ms(lambda: render_gbuffer(teapot, outputs=PHONG_INPUTS), rep)[0], 2)

    scene = load_scene(ROOT / "rendergraph" / "looks" / "scenes" / "textured.json", resolution=(size, size * 3 // 4))
    flat = Scene(scene.camera, scene.lights, scene.objects,
                 tuple(Material(m.name, m.ambient, m.diffuse, m.specular, m.shininess) for m in scene.materials))
    t = time.perf_counter()
    geo = scene.geometry()
    frames = compute_tangents(geo.positions, geo.normals, geo.uv, geo.faces)
    out["tangents_once_ms"] = round((time.perf_counter() - t) * 1e3, 2)
    out["textured_triangles"] = geo.n_faces
    for name, s in (("textured", scene), ("textured_flat", flat)):
        render_gbuffer(s, outputs=PHONG_INPUTS)
        out[f"{name}_gbuffer_ms"] = round(median_ms(lambda s=s: render_gbuffer(s, outputs=PHONG_INPUTS), rep)[0], 2)

    cam = scene.camera
    h, w = cam.height, cam.width
    view = cam.view_matrix()
    pos_view = transform_points(view, geo.positions)[:, :3]
    clip = transform_points(cam.projection_matrix(), pos_view)
    frags = rasterize(clip, geo.faces, w, h)
    uvp, duv = uv_footprint(frags.face_id, frags.bary, geo.faces, geo.uv, clip, w, h)
    out["uv_footprint_ms"] = round(median_ms(
        lambda: uv_footprint(frags.face_id, frags.bary, geo.faces, geo.uv, clip, w, h), rep)[0], 2)
    tex = scene.materials[1].diffuse_texture
    lod = texture_lod(duv, tex.width, tex.height)
    out["texture_lod_ms"] = round(median_ms(lambda: texture_lod(duv, tex.width, tex.height), rep)[0], 2)
    out["sample_all_pixels_ms"] = round(median_ms(lambda: sample(tex, uvp, lod), rep)[0], 2)
    normal = render_gbuffer(scene, outputs=["normal"])["normal"]
    nm = sample(scene.materials[1].normal_texture, uvp, lod)
    corner = frames.corner
    corner_view = np.concatenate([corner[..., :3] @ view[:3, :3].T, corner[..., 3:]], axis=-1)
    mapped = np.ones(geo.n_faces, bool)
    out["tangent_frames_ms"] = round(median_ms(lambda: tangent_frames(
        frags.face_id, frags.bary, geo.faces, corner_view, pos_view, normal, normal_map=nm, face_normal_map=mapped,
        face_scale=np.ones(geo.n_faces)), rep)[0], 2)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
