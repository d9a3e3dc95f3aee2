"""Our renderer against Mesa's CPU OpenGL (llvmpipe), same mesh, camera, resolution and work.

Needs the `bench` extra (`pip install ".[bench]"`, for moderngl) and Mesa's EGL/llvmpipe
(Debian: `apt-get install libegl-mesa0 libgl1-mesa-dri libegl1`). Every figure is the median
of ``--repeat`` frames, each with read-back; ours and llvmpipe's frames are taken
*alternately* (one of each in turn), so both see the same machine load, and every ratio is
ours / theirs from this one run.  Prints JSON: a header, then one entry per case:

* ``--cases``: llvmpipe's forward Phong into an 8-bit target, and its float G-buffer
  (position, normal, albedo as RGBA32F) read back; ours: the G-buffer pass's pure function
  (the seven outputs Phong reads) and G-buffer + Phong + tonemap.
* ``--look``: the default look (``graphs/deferred.json``).  llvmpipe does the float G-buffer
  with read-back, a 16-sample SSAO fragment shader (LearnOpenGL's, with our kernel and noise),
  a 4x4 box blur, and a depth-only shadow map plus forward Phong with 3x3 hardware PCF; its
  shadow map has *our* automatic size and our camera fit (the light matrices of our map).
  Ours: the pieces (``ssao`` 16 samples, the box ``blur``, map + shadow + Phong + tonemap),
  and the whole look as it ships (GTAO, edge-aware blur, camera-fitted map, Phong, tonemap)
  through a fresh ``Executor`` per frame with the memory cache off.  ``"default_look"``
  holds the whole look against llvmpipe's sum of its four parts: ``"ratio"``.

``cpu_ms`` figures are process CPU time (every thread, ours or llvmpipe's) per frame: on a
loaded machine they say what a frame costs when wall time says how long it waited.

    python benchmarks/peers.py [--repeat 15] [--cases teapot:512,bunny:1024] [--look teapot:512,teapot:1024]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np
from common import ROOT, machine, scene_path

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


def interleaved(frames: dict[str, Callable[[], object]], repeat: int) -> dict[str, dict[str, float]]:
    """Run every frame once (warm-up), then ``repeat`` rounds of one call each, in turn.

    Returns per name the median wall ``ms`` and process ``cpu_ms`` of a call."""
    for f in frames.values():
        f()
    wall: dict[str, list[float]] = {k: [] for k in frames}
    cpu: dict[str, list[float]] = {k: [] for k in frames}
    for _ in range(repeat):
        for k, f in frames.items():
            c, t = time.process_time(), time.perf_counter()
            f()
            wall[k].append(time.perf_counter() - t)
            cpu[k].append(time.process_time() - c)
    return {k: {"ms": round(statistics.median(wall[k]) * 1e3, 2), "cpu_ms": round(statistics.median(cpu[k]) * 1e3, 2)}
            for k in frames}


def _mesh_buffers(ctx, scene):
    geo = scene.geometry()
    tri = geo.positions[geo.faces].reshape(-1, 3).astype("f4")
    nrm = geo.normals[geo.faces].reshape(-1, 3).astype("f4")
    return ctx.buffer(tri.tobytes()), ctx.buffer(nrm.tobytes())


def gl_frames(ctx, scene, vbo_p, vbo_n) -> dict[str, Callable[[], object]]:
    """llvmpipe's forward Phong (8-bit) and float G-buffer frames, each with read-back."""
    import moderngl

    cam = scene.camera
    w, h = cam.width, cam.height
    view = cam.view_matrix()
    mvp = cam.projection_matrix() @ view
    light = next(l for l in scene.lights if l.kind == "directional")
    ldir = -(view[:3, :3] @ light.direction)
    out = {}
    for name, frag, targets in (("llvmpipe_phong", PHONG_FRAG, ["f1"]),
                                ("llvmpipe_gbuffer", GBUF_FRAG, ["f4", "f4", "f4"])):
        prog = ctx.program(vertex_shader=VERT, fragment_shader=frag)
        prog["mvp"].write(mvp.T.astype("f4").tobytes())
        prog["view"].write(view.T.astype("f4").tobytes())
        if "light_dir" in prog:
            prog["light_dir"].value = tuple(float(x) for x in ldir / np.linalg.norm(ldir))
        prog["albedo"].value = (0.8, 0.8, 0.8)
        vao = ctx.vertex_array(prog, [(vbo_p, "3f", "in_pos"), (vbo_n, "3f", "in_normal")])
        if targets == ["f1"]:
            colors = [ctx.texture((w, h), 4)]
        else:
            colors = [ctx.texture((w, h), 4, dtype="f4") for _ in targets]
        fbo = ctx.framebuffer(color_attachments=colors, depth_attachment=ctx.depth_texture((w, h)))

        def frame(fbo=fbo, vao=vao, targets=targets):
            fbo.use()
            ctx.enable(moderngl.DEPTH_TEST)
            fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
            vao.render(moderngl.TRIANGLES)
            if targets == ["f1"]:
                return np.frombuffer(fbo.read(components=4), dtype=np.uint8)
            return [np.frombuffer(fbo.read(components=4, attachment=i, dtype="f4"), dtype=np.float32)
                    for i in range(len(targets))]

        out[name] = frame
    return out


QUAD_VERT = """
#version 330
in vec2 in_xy;
out vec2 uv;
void main() { uv = in_xy * 0.5 + 0.5; gl_Position = vec4(in_xy, 0.0, 1.0); }
"""
SSAO_FRAG = """
#version 330
uniform sampler2D g_pos;     // view-space position, w = linear depth (0 where empty)
uniform sampler2D g_normal;
uniform sampler2D noise_tex; // 4x4 rotation vectors, repeat
uniform vec3 samples[64];
uniform int n_samples;
uniform mat4 projection;
uniform vec2 noise_scale;
uniform float radius;
uniform float bias;
in vec2 uv;
out float ao;
void main() {
    vec4 p = texture(g_pos, uv);
    if (p.w <= 0.0) { ao = 1.0; return; }
    vec3 n = normalize(texture(g_normal, uv).xyz);
    vec3 r = texture(noise_tex, uv * noise_scale).xyz;
    vec3 t = normalize(r - n * dot(r, n));
    mat3 tbn = mat3(t, cross(n, t), n);
    float occ = 0.0;
    for (int i = 0; i < n_samples; ++i) {
        vec3 s = p.xyz + tbn * samples[i] * radius;
        vec4 o = projection * vec4(s, 1.0);
        o.xy = o.xy / o.w * 0.5 + 0.5;
        float z = texture(g_pos, o.xy).z;
        float range = smoothstep(0.0, 1.0, radius / abs(p.z - z));
        occ += (z >= s.z + bias ? 1.0 : 0.0) * range;
    }
    ao = 1.0 - occ / float(n_samples);
}
"""
BLUR_FRAG = """
#version 330
uniform sampler2D src;
in vec2 uv;
out float result;
void main() {
    vec2 texel = 1.0 / vec2(textureSize(src, 0));
    float acc = 0.0;
    for (int x = -2; x < 2; ++x)
        for (int y = -2; y < 2; ++y)
            acc += texture(src, uv + vec2(float(x), float(y)) * texel).r;
    result = acc / 16.0;
}
"""
DEPTH_FRAG = """
#version 330
void main() {}
"""
SHADOW_VERT = """
#version 330
uniform mat4 mvp;
uniform mat4 view;
uniform mat4 light_mvp;
in vec3 in_pos;
in vec3 in_normal;
out vec3 v_pos;
out vec3 v_normal;
out vec4 v_light;
void main() {
    v_pos = (view * vec4(in_pos, 1.0)).xyz;
    v_normal = mat3(view) * in_normal;
    v_light = light_mvp * vec4(in_pos, 1.0);
    gl_Position = mvp * vec4(in_pos, 1.0);
}
"""
SHADOW_PHONG_FRAG = """
#version 330
uniform sampler2DShadow shadow_map;
uniform vec3 light_dir;
uniform vec3 albedo;
in vec3 v_pos;
in vec3 v_normal;
in vec4 v_light;
out vec4 color;
void main() {
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;
    vec3 lp = v_light.xyz / v_light.w * 0.5 + 0.5;
    float vis = 0.0;   // 3x3 PCF with hardware depth comparison
    vec2 texel = 1.0 / vec2(textureSize(shadow_map, 0));
    for (int x = -1; x <= 1; ++x)
        for (int y = -1; y <= 1; ++y)
            vis += texture(shadow_map, vec3(lp.xy + vec2(x, y) * texel, lp.z - 0.002));
    vis /= 9.0;
    vec3 v = normalize(-v_pos);
    float ndl = max(dot(n, light_dir), 0.0);
    vec3 h = normalize(light_dir + v);
    float spec = ndl > 0.0 ? pow(max(dot(n, h), 0.0), 32.0) : 0.0;
    vec3 c = 0.2 * albedo + vis * (albedo * ndl + 0.3 * spec);
    color = vec4(pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2)), 1.0);
}
"""


def gl_look_frames(ctx, scene, vbo_p, vbo_n, shadow_map, samples=16) -> dict[str, Callable[[], object]]:
    """llvmpipe: a 16-sample SSAO pass + 4x4 blur over a float G-buffer, and a depth-only shadow
    map of ``shadow_map``'s size and light matrices + forward Phong with 3x3 PCF; each frame
    with read-back, like ours."""
    import moderngl

    from rendergraph.render.ssao import (
        DEFAULT_BIAS,
        DEFAULT_RADIUS,
        ssao_kernel,
        ssao_noise,
    )

    cam = scene.camera
    w, h = cam.width, cam.height
    view = cam.view_matrix()
    proj = cam.projection_matrix()
    out = {}
    # The G-buffer the SSAO reads (its frame is gl_frames' llvmpipe_gbuffer).
    gprog = ctx.program(vertex_shader=VERT, fragment_shader=GBUF_FRAG)
    gprog["mvp"].write((proj @ view).T.astype("f4").tobytes())
    gprog["view"].write(view.T.astype("f4").tobytes())
    gprog["albedo"].value = (0.8, 0.8, 0.8)
    gvao = ctx.vertex_array(gprog, [(vbo_p, "3f", "in_pos"), (vbo_n, "3f", "in_normal")])
    gtex = [ctx.texture((w, h), 4, dtype="f4") for _ in range(3)]
    for t in gtex:
        t.filter = (moderngl.NEAREST, moderngl.NEAREST)
        t.repeat_x = t.repeat_y = False
    gfbo = ctx.framebuffer(color_attachments=gtex, depth_attachment=ctx.depth_texture((w, h)))
    gfbo.use()
    ctx.enable(moderngl.DEPTH_TEST)
    gfbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
    gvao.render(moderngl.TRIANGLES)
    ctx.finish()
    quad = ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4").tobytes())
    sprog = ctx.program(vertex_shader=QUAD_VERT, fragment_shader=SSAO_FRAG)
    kern = np.zeros((64, 3), "f4")
    kern[:samples] = ssao_kernel(samples, 0)
    sprog["samples"].write(kern.tobytes())
    sprog["n_samples"].value = samples
    sprog["projection"].write(proj.T.astype("f4").tobytes())
    sprog["noise_scale"].value = (w / 4.0, h / 4.0)
    sprog["radius"].value = DEFAULT_RADIUS
    sprog["bias"].value = DEFAULT_BIAS
    noise = ctx.texture((4, 4), 3, ssao_noise(4, 0).astype("f4").tobytes(), dtype="f4")
    noise.filter = (moderngl.NEAREST, moderngl.NEAREST)
    gtex[0].use(0)
    gtex[1].use(1)
    noise.use(2)
    sprog["g_pos"].value, sprog["g_normal"].value, sprog["noise_tex"].value = 0, 1, 2
    svao = ctx.vertex_array(sprog, [(quad, "2f", "in_xy")])
    ao_tex = ctx.texture((w, h), 1, dtype="f4")
    ao_fbo = ctx.framebuffer(color_attachments=[ao_tex])
    bprog = ctx.program(vertex_shader=QUAD_VERT, fragment_shader=BLUR_FRAG)
    bvao = ctx.vertex_array(bprog, [(quad, "2f", "in_xy")])
    blur_tex = ctx.texture((w, h), 1, dtype="f4")
    blur_fbo = ctx.framebuffer(color_attachments=[blur_tex])

    def ssao_frame():
        ctx.disable(moderngl.DEPTH_TEST)
        ao_fbo.use()
        svao.render(moderngl.TRIANGLE_STRIP)
        return np.frombuffer(ao_fbo.read(components=1, dtype="f4"), dtype=np.float32)

    def blur_frame():
        ao_tex.use(3)
        bprog["src"].value = 3
        blur_fbo.use()
        bvao.render(moderngl.TRIANGLE_STRIP)
        return np.frombuffer(blur_fbo.read(components=1, dtype="f4"), dtype=np.float32)

    out["llvmpipe_ssao16"] = ssao_frame
    out["llvmpipe_blur"] = blur_frame

    light = next(l for l in scene.lights if l.kind == "directional" and l.casts_shadows)
    map_resolution = shadow_map.resolution
    light_mvp = shadow_map.projection @ shadow_map.view
    dprog = ctx.program(vertex_shader=VERT, fragment_shader=DEPTH_FRAG)
    dprog["mvp"].write(light_mvp.T.astype("f4").tobytes())
    dvao = ctx.vertex_array(dprog, [(vbo_p, "3f", "in_pos")])
    shadow_tex = ctx.depth_texture((map_resolution, map_resolution))
    shadow_tex.compare_func = "<="
    shadow_tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
    shadow_fbo = ctx.framebuffer(depth_attachment=shadow_tex)
    pprog = ctx.program(vertex_shader=SHADOW_VERT, fragment_shader=SHADOW_PHONG_FRAG)
    pprog["mvp"].write((proj @ view).T.astype("f4").tobytes())
    pprog["view"].write(view.T.astype("f4").tobytes())
    pprog["light_mvp"].write(light_mvp.T.astype("f4").tobytes())
    ldir = -(view[:3, :3] @ light.direction)
    pprog["light_dir"].value = tuple(float(x) for x in ldir / np.linalg.norm(ldir))
    pprog["albedo"].value = (0.8, 0.8, 0.8)
    pvao = ctx.vertex_array(pprog, [(vbo_p, "3f", "in_pos"), (vbo_n, "3f", "in_normal")])
    color_fbo = ctx.framebuffer(color_attachments=[ctx.texture((w, h), 4)], depth_attachment=ctx.depth_texture((w, h)))

    def shadow_frame():
        ctx.enable(moderngl.DEPTH_TEST)
        shadow_fbo.use()
        shadow_fbo.clear(depth=1.0)
        dvao.render(moderngl.TRIANGLES)
        shadow_tex.use(4)
        pprog["shadow_map"].value = 4
        color_fbo.use()
        color_fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
        pvao.render(moderngl.TRIANGLES)
        return np.frombuffer(color_fbo.read(components=4), dtype=np.uint8)

    out["llvmpipe_shadowmap_phong"] = shadow_frame
    return out


def ours_look_frames(scene, scene_source: str) -> dict[str, Callable[[], object]]:
    """Our pieces of the llvmpipe comparison (SSAO 16, box blur, map + shadow + Phong +
    tonemap) and our whole default look as it ships, through the executor."""
    from rendergraph import Executor, Graph
    from rendergraph.render.blur import box_blur
    from rendergraph.render.gbuffer import render_gbuffer
    from rendergraph.render.phong import shade_phong
    from rendergraph.render.shadow import shadow_visibility
    from rendergraph.render.shadow_map import render_shadow_map
    from rendergraph.render.ssao import ssao
    from rendergraph.render.tonemap import tonemap

    g = render_gbuffer(scene)
    proj = scene.camera.projection_matrix()
    view = scene.camera.view_matrix()
    a = ssao(g["position"], g["normal"], proj, depth=g["depth"])

    def shadow_phong():
        m = render_shadow_map(scene)
        vis = shadow_visibility(g["position"], g["normal"], m, view, mask=g["mask"])
        c = shade_phong(g["position"], g["normal"], g["albedo"], g["specular"], g["shininess"], scene.lights, view,
                        ambient_albedo=g["ambient"], mask=g["mask"], visibility=vis)
        return tonemap(c)

    graph = Graph.load(ROOT / "graphs" / "deferred.json")
    sets = [f"scene.width={scene.camera.width}", f"scene.height={scene.camera.height}"]
    Executor().run(graph, scene=scene_source, overrides=sets)  # loads the mesh into the process memo

    return {"ours_ssao16": lambda: ssao(g["position"], g["normal"], proj, depth=g["depth"]),
            "ours_blur": lambda: box_blur(a, depth=g["depth"]),
            "ours_shadowmap_shadow_phong": shadow_phong,
            "ours_whole_look": lambda: Executor(memory_cache_bytes=0).run(graph, scene=scene_source, overrides=sets)}


def ours_frames(scene) -> dict[str, Callable[[], object]]:
    from rendergraph.render.gbuffer import render_gbuffer
    from rendergraph.render.phong import shade_phong
    from rendergraph.render.tonemap import tonemap

    want = ("position", "normal", "albedo", "ambient", "specular", "shininess", "mask")

    def gbuffer():
        return render_gbuffer(scene, outputs=want)

    def full():
        g = gbuffer()
        c = shade_phong(g["position"], g["normal"], g["albedo"], g["specular"], g["shininess"], scene.lights,
                        scene.camera.view_matrix(), ambient_albedo=g["ambient"], mask=g["mask"])
        return tonemap(c)

    return {"ours_gbuffer": gbuffer, "ours_gbuffer_phong_tonemap": full}


def _flat(times: dict[str, dict[str, float]]) -> dict[str, float]:
    out = {}
    for k, v in times.items():
        out[f"{k}_ms"] = v["ms"]
        out[f"{k}_cpu_ms"] = v["cpu_ms"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--cases", default="teapot:512,teapot:1024,bunny:512,bunny:1024,bunny1m:1024")
    ap.add_argument("--look", default="teapot:512,teapot:1024", help="cases of the default look")
    args = ap.parse_args()
    try:
        import moderngl
    except ImportError:
        raise SystemExit("moderngl is not installed: pip install '.[bench]' (and Mesa: libegl-mesa0 "
                         "libgl1-mesa-dri libegl1)") from None
    from rendergraph.render.shadow_map import render_shadow_map
    from rendergraph.scene import load_scene

    try:  # what every Executor does; the pure functions below get it too
        from rendergraph.heap import reuse_freed_memory
    except ImportError:  # a tree from before rendergraph/heap.py (for before/after figures)
        pass
    else:
        reuse_freed_memory()
    ctx = moderngl.create_standalone_context(backend="egl")
    results = [{"machine": machine(), "gl_renderer": ctx.info["GL_RENDERER"], "repeat": args.repeat}]
    for case in [c for c in args.cases.split(",") if c]:
        name, res = case.split(":")
        scene = load_scene(scene_path(name)).with_resolution(int(res), int(res))
        vbo_p, vbo_n = _mesh_buffers(ctx, scene)
        t = interleaved({**gl_frames(ctx, scene, vbo_p, vbo_n), **ours_frames(scene)}, args.repeat)
        row = {"case": case, "triangles": scene.geometry().n_faces, **_flat(t)}
        row["ratio_gbuffer_vs_llvmpipe_gbuffer"] = round(t["ours_gbuffer"]["ms"] / t["llvmpipe_gbuffer"]["ms"], 2)
        row["ratio_full_vs_llvmpipe_phong"] = round(t["ours_gbuffer_phong_tonemap"]["ms"] / t["llvmpipe_phong"]["ms"],
                                                    2)
        results.append(row)
        print(json.dumps(row), file=sys.stderr)
    for case in [c for c in args.look.split(",") if c]:
        name, res = case.split(":")
        source = scene_path(name)
        scene = load_scene(source).with_resolution(int(res), int(res))
        shadow_map = render_shadow_map(scene)  # our automatic size and camera fit, for both
        vbo_p, vbo_n = _mesh_buffers(ctx, scene)
        frames = {**gl_frames(ctx, scene, vbo_p, vbo_n), **gl_look_frames(ctx, scene, vbo_p, vbo_n, shadow_map),
                  **ours_look_frames(scene, source)}
        frames.pop("llvmpipe_phong")
        t = interleaved(frames, args.repeat)
        parts = ("llvmpipe_gbuffer", "llvmpipe_ssao16", "llvmpipe_blur", "llvmpipe_shadowmap_phong")
        llvm_sum = sum(t[k]["ms"] for k in parts)
        llvm_cpu = sum(t[k]["cpu_ms"] for k in parts)
        row = {"case": f"default look {case}", "shadow_map_texels": shadow_map.resolution, **_flat(t),
               "ratio_ssao": round(t["ours_ssao16"]["ms"] / t["llvmpipe_ssao16"]["ms"], 2),
               "ratio_blur": round(t["ours_blur"]["ms"] / t["llvmpipe_blur"]["ms"], 2),
               "ratio_shadowmap_phong": round(t["ours_shadowmap_shadow_phong"]["ms"]
                                              / t["llvmpipe_shadowmap_phong"]["ms"], 2),
               "default_look": {"ours_ms": t["ours_whole_look"]["ms"], "llvmpipe_sum_ms": round(llvm_sum, 2),
                                "ratio": round(t["ours_whole_look"]["ms"] / llvm_sum, 2),
                                "ours_cpu_ms": t["ours_whole_look"]["cpu_ms"], "llvmpipe_sum_cpu_ms": round(llvm_cpu, 2),
                                "cpu_ratio": round(t["ours_whole_look"]["cpu_ms"] / llvm_cpu, 2),
                                "vs_seed_60s": round(60e3 / t["ours_whole_look"]["ms"])}}
        results.append(row)
        print(json.dumps(row), file=sys.stderr)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
