"""Our G-buffer + Phong against Mesa's CPU OpenGL (llvmpipe), same mesh, camera and resolution.

Needs the `bench` extra (`pip install ".[bench]"`, for moderngl) and Mesa's EGL/llvmpipe
(Debian: `apt-get install libegl-mesa0 libgl1-mesa-dri libegl1`). Prints JSON with, per case,
the median ms of: llvmpipe forward Phong to an 8-bit target with read-back; llvmpipe float
G-buffer (position, normal, albedo as RGBA32F) with read-back to numpy; our G-buffer pass;
our G-buffer + Phong + tonemap; and the ratios ours / theirs measured in this same run.

    python benchmarks/peers.py [--repeat 15] [--cases teapot:512,bunny:1024]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from common import machine, median_ms, scene_path

VERT = """
#version 330
uniform mat4 mvp;
uniform mat4 view;
in vec3 in_pos;
in vec3 in_normal;
out vec3 v_pos;
out vec3 v_normal;
void main() {
    v_pos = (view * vec4(in_pos, 1.0)).xyz;
    v_normal = mat3(view) * in_normal;
    gl_Position = mvp * vec4(in_pos, 1.0);
}
"""
PHONG_FRAG = """
#version 330
uniform vec3 light_dir;   // toward the light, view space
uniform vec3 albedo;
in vec3 v_pos;
in vec3 v_normal;
out vec4 color;
void main() {
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;
    vec3 v = normalize(-v_pos);
    float ndl = max(dot(n, light_dir), 0.0);
    vec3 h = normalize(light_dir + v);
    float spec = ndl > 0.0 ? pow(max(dot(n, h), 0.0), 32.0) : 0.0;
    vec3 c = 0.2 * albedo + albedo * ndl + 0.3 * spec;
    color = vec4(pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2)), 1.0);
}
"""
GBUF_FRAG = """
#version 330
uniform vec3 albedo;
in vec3 v_pos;
in vec3 v_normal;
layout(location = 0) out vec4 o_pos;
layout(location = 1) out vec4 o_normal;
layout(location = 2) out vec4 o_albedo;
void main() {
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;
    o_pos = vec4(v_pos, -v_pos.z);
    o_normal = vec4(n, 1.0);
    o_albedo = vec4(albedo, 1.0);
}
"""


def gl_case(ctx, scene, repeat):
    import moderngl

    cam = scene.camera
    geo = scene.geometry()
    w, h = cam.width, cam.height
    tri = geo.positions[geo.faces].reshape(-1, 3).astype("f4")
    nrm = geo.normals[geo.faces].reshape(-1, 3).astype("f4")
    view = cam.view_matrix()
    mvp = cam.projection_matrix() @ view
    light = next(l for l in scene.lights if l.kind == "directional")
    ldir = -(view[:3, :3] @ light.direction)
    out = {}
    for name, frag, targets in (("llvmpipe_phong_ms", PHONG_FRAG, ["f1"]),
                                ("llvmpipe_gbuffer_ms", GBUF_FRAG, ["f4", "f4", "f4"])):
        prog = ctx.program(vertex_shader=VERT, fragment_shader=frag)
        prog["mvp"].write(mvp.T.astype("f4").tobytes())
        prog["view"].write(view.T.astype("f4").tobytes())
        if "light_dir" in prog:
            prog["light_dir"].value = tuple(float(x) for x in ldir / np.linalg.norm(ldir))
        prog["albedo"].value = (0.8, 0.8, 0.8)
        vbo_p = ctx.buffer(tri.tobytes())
        vbo_n = ctx.buffer(nrm.tobytes())
        vao = ctx.vertex_array(prog, [(vbo_p, "3f", "in_pos"), (vbo_n, "3f", "in_normal")])
        if targets == ["f1"]:
            colors = [ctx.texture((w, h), 4)]
        else:
            colors = [ctx.texture((w, h), 4, dtype="f4") for _ in targets]
        fbo = ctx.framebuffer(color_attachments=colors, depth_attachment=ctx.depth_texture((w, h)))

        def frame():
            fbo.use()
            ctx.enable(moderngl.DEPTH_TEST)
            fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
            vao.render(moderngl.TRIANGLES)
            if targets == ["f1"]:
                return np.frombuffer(fbo.read(components=4), dtype=np.uint8)
            return [np.frombuffer(fbo.read(components=4, attachment=i, dtype="f4"), dtype=np.float32)
                    for i in range(len(targets))]

        frame()
        out[name] = round(median_ms(frame, repeat)[0], 2)
        for obj in (vao, vbo_p, vbo_n, fbo, *colors, prog):
            obj.release()
    return out


def ours_case(scene, repeat):
    from rendergraph.passes.gbuffer import render_gbuffer
    from rendergraph.passes.phong import shade_phong
    from rendergraph.passes.tonemap import tonemap

    want = ("position", "normal", "albedo", "ambient", "specular", "shininess", "mask")

    def gbuffer():
        return render_gbuffer(scene, outputs=want)

    def full():
        g = gbuffer()
        c = shade_phong(g["position"], g["normal"], g["albedo"], g["specular"], g["shininess"], scene.lights,
                        scene.camera.view_matrix(), ambient_albedo=g["ambient"], mask=g["mask"])
        return tonemap(c)

    full()
    return {"ours_gbuffer_ms": round(median_ms(gbuffer, repeat)[0], 2),
            "ours_gbuffer_phong_tonemap_ms": round(median_ms(full, repeat)[0], 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--cases", default="teapot:512,teapot:1024,bunny:512,bunny:1024,bunny1m:1024")
    args = ap.parse_args()
    try:
        import moderngl
    except ImportError:
        raise SystemExit("moderngl is not installed: pip install '.[bench]' (and Mesa: libegl-mesa0 "
                         "libgl1-mesa-dri libegl1)") from None
    from rendergraph.scene import load_scene

    ctx = moderngl.create_standalone_context(backend="egl")
    results = [{"machine": machine(), "gl_renderer": ctx.info["GL_RENDERER"]}]
    for case in args.cases.split(","):
        name, res = case.split(":")
        scene = load_scene(scene_path(name)).with_resolution(int(res), int(res))
        row = {"case": case, "triangles": scene.geometry().n_faces}
        row.update(gl_case(ctx, scene, args.repeat))
        row.update(ours_case(scene, args.repeat))
        row["ratio_gbuffer_vs_llvmpipe_gbuffer"] = round(row["ours_gbuffer_ms"] / row["llvmpipe_gbuffer_ms"], 2)
        row["ratio_full_vs_llvmpipe_phong"] = round(row["ours_gbuffer_phong_tonemap_ms"] / row["llvmpipe_phong_ms"], 2)
        results.append(row)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
