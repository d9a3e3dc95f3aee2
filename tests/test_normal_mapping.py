"""Textured materials in the G-buffer: base colour, normal maps, tangents; materials from files; bad input."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image

from rendergraph import Executor, Graph
from rendergraph.errors import SceneError, SceneFileNotFoundError
from rendergraph.imageio import srgb_to_linear
from rendergraph.render.gbuffer import GBUFFER_PORTS, render_gbuffer
from rendergraph.render.normal_map import perturb_normals_reference
from rendergraph.render.phong import shade_phong
from rendergraph.render.texture import sample_reference
from rendergraph.scene import Camera, Light, Material, MeshObject, Scene, load_scene
from rendergraph.scene.textures import Texture, TextureFallbackWarning

ROOT = Path(__file__).parent.parent
MODEL = ROOT / "rendergraph" / "looks" / "scenes" / "textured"
A = 0.4  # tilt of the test normal maps, radians


def wall(*, nmap=None, base=None, scale=1.0, mirror=False, back=False, w=16, h=12, diffuse=(0.5, 0.5, 0.5)):
    """A camera at the origin facing a wall at z = -5 with uv = (x, y) mapped onto [0, 1]^2.

    ``mirror`` flips u (handedness -1); ``back`` turns the wall's front away from the camera.
    """
    half = 10.0
    pos = np.array([[-half, -half, -5], [half, -half, -5], [half, half, -5], [-half, half, -5]], float)
    uv = (pos[:, :2] + half) / (2 * half)
    if mirror:
        uv[:, 0] = 1.0 - uv[:, 0]
    faces, normal = [[0, 1, 2], [0, 2, 3]], [0.0, 0.0, 1.0]
    if back:
        faces, normal = [[0, 2, 1], [0, 3, 2]], [0.0, 0.0, -1.0]
    obj = MeshObject("wall", pos, np.array(faces), np.tile(normal, (4, 1)), uv)
    mat = Material("m", diffuse=diffuse, specular=0.3, shininess=20, diffuse_texture=base, normal_texture=nmap,
                   normal_scale=scale)
    cam = Camera(position=np.zeros(3), target=np.array([0, 0, -1.0]), fov_y_deg=60, width=w, height=h)
    lights = (Light("ambient", intensity=0.2), Light("directional", direction=[0.3, -0.2, -1.0]),
              Light("point", position=[1.0, 2.0, -1.0]))
    return Scene(cam, lights, (obj,), (mat,))


def constant_map(m) -> Texture:
    """A normal map encoding the tangent-space normal ``m`` everywhere."""
    return Texture.from_array(np.broadcast_to(0.5 + 0.5 * np.asarray(m, float), (4, 4, 3)))


def shade(scene: Scene, g: dict) -> np.ndarray:
    return shade_phong(g["position"], g["normal"], g["albedo"], g["specular"], g["shininess"], scene.lights,
                       scene.camera.view_matrix(), ambient_albedo=g["ambient"], mask=g["mask"])


# -- normal maps ---------------------------------------------------------------------------


def test_flat_normal_map_leaves_the_image_unchanged(errstate):
    # Rule: the tangent-space normal (0, 0, 1), stored as (0.5, 0.5, 1), is the surface normal.
    plain, flat = wall(), wall(nmap=Texture.from_array(np.full((8, 8, 3), [0.5, 0.5, 1.0])))
    g0, g1 = render_gbuffer(plain), render_gbuffer(flat)
    np.testing.assert_allclose(g1["normal"], g0["normal"], atol=1e-7)
    np.testing.assert_allclose(shade(flat, g1), shade(plain, g0), rtol=1e-6, atol=1e-7)


def test_flat_normal_map_on_the_teapot_changes_only_rounding(errstate):
    from rendergraph.scene import builtin_scene

    plain = builtin_scene("teapot", resolution=6, width=48, height=48)
    flat_map = Texture.from_array(np.full((4, 4, 3), [0.5, 0.5, 1.0]))
    mats = tuple(Material(m.name, m.ambient, m.diffuse, m.specular, m.shininess, normal_texture=flat_map)
                 for m in plain.materials)
    mapped = Scene(plain.camera, plain.lights, plain.objects, mats)
    g0, g1 = render_gbuffer(plain), render_gbuffer(mapped)
    np.testing.assert_allclose(g1["normal"], g0["normal"], atol=1e-6)


@pytest.mark.parametrize("m, expect, mirror", [
    ((np.sin(A), 0.0, np.cos(A)), (np.sin(A), 0.0, np.cos(A)), False),   # red tilts toward T = +u = +x
    ((0.0, np.sin(A), np.cos(A)), (0.0, np.sin(A), np.cos(A)), False),   # green tilts toward B = +v = +y
    ((np.sin(A), 0.0, np.cos(A)), (-np.sin(A), 0.0, np.cos(A)), True),   # mirrored u: T = -x
    ((0.0, np.sin(A), np.cos(A)), (0.0, np.sin(A), np.cos(A)), True),    # ... but B stays +v
])
def test_tilted_normal_map_rotates_the_normal_in_the_tangent_frame(m, expect, mirror, errstate):
    g = render_gbuffer(wall(nmap=constant_map(m), mirror=mirror), outputs=["normal", "tangent"])
    np.testing.assert_allclose(g["normal"], np.broadcast_to(expect, g["normal"].shape), atol=2e-6)
    t = (-1.0, 0, 0, -1) if mirror else (1.0, 0, 0, 1)
    np.testing.assert_allclose(g["tangent"], np.broadcast_to(t, g["tangent"].shape), atol=1e-6)


@pytest.mark.parametrize("scale", [0.0, 0.5, 2.0, -1.0])
def test_normal_scale_multiplies_the_slopes(scale, errstate):
    # Rule (glTF normalTexture.scale): normal = normalize((x * s, y * s, z)).
    m = np.array([np.sin(A), 0.0, np.cos(A)])
    g = render_gbuffer(wall(nmap=constant_map(m), scale=scale), outputs=["normal"])
    e = np.array([m[0] * scale, 0.0, m[2]])
    np.testing.assert_allclose(g["normal"][3, 4], e / np.linalg.norm(e), atol=2e-6)


def test_visible_back_face_turns_the_whole_frame(errstate):
    # Rule: a two-sided back face is lit as its front; its tangent frame turns round with N, so
    # the perturbed normal still faces the eye and is the mirror of the front's.
    m = (np.sin(A), 0.0, np.cos(A))
    g = render_gbuffer(wall(nmap=constant_map(m), back=True), outputs=["normal", "tangent"], cull="none")
    n = g["normal"][3, 4].astype(np.float64)
    assert n[2] == pytest.approx(np.cos(A), abs=2e-6) and np.linalg.norm(n) == pytest.approx(1.0, abs=1e-6)
    # The front side's frame is T = (1, 0, 0), N = (0, 0, -1), w = -1 (uv winds against it);
    # its perturbed normal is T sin A + N cos A, and the back face shows its negation.
    np.testing.assert_allclose(n, -(np.array([1.0, 0, 0]) * np.sin(A) + np.array([0, 0, -1.0]) * np.cos(A)),
                               atol=2e-6)


def test_kernel_matches_the_numpy_formula(errstate):
    rng = np.random.default_rng(3)
    nmap = Texture.from_array(rng.random((16, 16, 3)) * 0.6 + [0.2, 0.2, 0.4])
    scene = wall(nmap=nmap, scale=1.3, w=24, h=20)
    plain = render_gbuffer(wall(w=24, h=20), outputs=["normal"])["normal"]
    g = render_gbuffer(scene, outputs=["normal", "tangent", "uv"])
    # At magnification the LOD is 0; sample the map at the G-buffer's uv and apply the formula.
    texel = sample_reference(nmap, g["uv"].astype(np.float64), np.zeros(g["uv"].shape[:2]))
    expect = perturb_normals_reference(plain, g["tangent"], texel, 1.3)
    np.testing.assert_allclose(g["normal"], expect, atol=5e-5)  # float32 uv vs the kernel's float64


def test_tangent_output_is_optional_unit_and_perpendicular(errstate):
    from rendergraph.scene import builtin_scene

    scene = builtin_scene("teapot", resolution=6, width=48, height=48)
    assert "tangent" not in render_gbuffer(scene)
    assert set(render_gbuffer(scene)) == set(GBUFFER_PORTS)
    g = render_gbuffer(scene, outputs=["tangent", "normal", "mask"])
    t, n, covered = g["tangent"].astype(np.float64), g["normal"].astype(np.float64), g["mask"][..., 0] > 0
    np.testing.assert_allclose(np.linalg.norm(t[covered, :3], axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(np.einsum("ij,ij->i", t[covered, :3], n[covered]), 0.0, atol=1e-5)
    assert set(np.unique(t[covered, 3])) <= {-1.0, 1.0}
    assert (t[~covered] == 0).all()


# -- base colour -----------------------------------------------------------------------------


def test_base_colour_texture_multiplies_albedo_and_ambient(errstate):
    tex = Texture.from_array(np.full((3, 3, 3), [0.5, 0.25, 1.0]))
    g = render_gbuffer(wall(base=tex, diffuse=(0.8, 0.4, 0.2)))
    np.testing.assert_allclose(g["albedo"], np.broadcast_to([0.4, 0.1, 0.2], g["albedo"].shape), rtol=1e-6)
    np.testing.assert_allclose(g["ambient"], g["albedo"])


def test_base_colour_follows_uv(errstate):
    # A 2 x 1 texture, left red and right blue, clamped: red fades into blue across the wall,
    # each pixel the bilinear sample at its uv (the view is magnified: LOD 0).
    tex = Texture.from_array(np.array([[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]]), wrap="clamp")
    g = render_gbuffer(wall(base=tex, diffuse=1.0, w=16, h=8), outputs=["albedo", "uv"])
    a = g["albedo"]
    expect = sample_reference(tex, g["uv"].astype(np.float64), np.zeros((8, 16)))
    np.testing.assert_allclose(a, expect, atol=1e-5)
    assert a[0, 0, 0] > 0.6 and a[0, -1, 2] > 0.6
    assert (np.diff(a[0, :, 0]) < 0).all()


def _receding_plane(texture: Texture, shift: float = 0.0) -> Scene:
    """A 80 x 80 floor running to the horizon, uv repeating 16 times, seen from 1 unit above it."""
    plane = MeshObject("floor", np.array([[-40, 0, -80], [40, 0, -80], [40, 0, 0], [-40, 0, 0.0]]),
                       np.array([[0, 2, 1], [0, 3, 2]]), np.tile([0, 1.0, 0], (4, 1)),
                       np.array([[0, 16], [16, 16], [16, 0], [0, 0.0]]))
    cam = Camera(position=[shift, 1.0, 0.0], target=[shift, 0.6, -10.0], fov_y_deg=50, width=64, height=48)
    return Scene(cam, (), (plane,), (Material("m", diffuse=1.0, diffuse_texture=texture),))


def test_mip_selection_on_a_receding_plane_does_not_shimmer(errstate):
    # An 8 x 8 checker (mean 0.5) on a floor running to the horizon.  With trilinear mip
    # selection the distant rows, where a pixel covers many squares, average to the texture's
    # mean and stay put when the camera moves by a fraction of a pixel; the near rows still
    # show the checker.  Point-sampling level 0 alone aliases and shimmers in the distance.
    squares = np.arange(64) // 8
    mipped = Texture.from_array((np.add.outer(squares, squares) % 2).astype(float))
    level0 = Texture(mipped.levels[:1])

    def albedo(tex: Texture, shift: float = 0.0) -> np.ndarray:
        return render_gbuffer(_receding_plane(tex, shift), outputs=["albedo"])["albedo"][..., 0]

    mask = render_gbuffer(_receding_plane(mipped), outputs=["mask"])["mask"][..., 0]
    first = int(np.flatnonzero(mask.all(axis=1))[0])
    far, near = slice(first, first + 5), slice(40, 48)
    a, b = albedo(mipped), albedo(mipped, 0.37)
    assert abs(a[far].mean() - 0.5) < 0.02 and a[far].std() < 0.05
    assert np.abs(b[far] - a[far]).max() < 0.1
    assert a[near].std() > 0.3  # not blurred where the texture is resolved
    n, nb = albedo(level0), albedo(level0, 0.37)
    assert n[far].std() > 0.3 and np.abs(nb[far] - n[far]).max() > 0.5  # what the mips prevent


# -- materials from files --------------------------------------------------------------------


def test_generated_gltf_model_has_textures_and_normal_maps():
    scene = load_scene(MODEL / "textured.gltf")
    by_name = {m.name: m for m in scene.materials}
    for name in ("brick", "tiles"):
        m = by_name[name]
        assert isinstance(m.diffuse_texture, Texture) and m.diffuse_texture.colorspace == "srgb"
        assert isinstance(m.normal_texture, Texture) and m.normal_texture.colorspace == "linear"
        assert m.normal_scale == 1.0 and m.diffuse_texture.wrap == ("repeat", "repeat")
    # Factors come from the JSON without trimesh's 8-bit rounding.
    assert by_name["brick"].diffuse.tolist() == [1.0, 1.0, 1.0]
    base = np.asarray(Image.open(MODEL / "brick_basecolor.png").convert("RGB")) / 255.0
    np.testing.assert_array_equal(by_name["brick"].diffuse_texture.levels[0], srgb_to_linear(base).astype(np.float32))
    total = sum(f.stat().st_size for f in MODEL.iterdir())
    assert total < 200 * 1024


def test_textured_graph_renders_textures_and_normal_maps(tmp_path):
    scene = load_scene(ROOT / "rendergraph" / "looks" / "scenes" / "textured.json", resolution=(96, 72))
    assert [m.name for m in scene.materials] == ["ground", "brick", "tiles"]
    g = render_gbuffer(scene, outputs=["albedo", "normal", "material_id"])
    plain = render_gbuffer(Scene(scene.camera, scene.lights, scene.objects,
                                 tuple(Material(m.name, m.ambient, m.diffuse, m.specular, m.shininess)
                                       for m in scene.materials)), outputs=["albedo", "normal"])
    for mid in (1, 2):
        sel = g["material_id"][..., 0] == mid
        assert sel.sum() > 200
        assert g["albedo"][sel].std(axis=0).max() > 0.02  # textured, not flat
        assert (np.abs(g["normal"][sel] - plain["normal"][sel]).max(axis=1) > 0.05).mean() > 0.2  # bumpy
    ground = g["material_id"][..., 0] == 0
    np.testing.assert_array_equal(g["normal"][ground], plain["normal"][ground])
    r = Executor().run(Graph.load(ROOT / "graphs" / "textured.json"), overrides=["scene.width=64", "scene.height=48"])
    assert r["tm.image"].shape == (48, 64, 3) and r["tm.image"].std() > 10


def test_glb_with_embedded_image_and_sampler(tmp_path):
    img = Image.fromarray(np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8))
    box = trimesh.creation.box()
    box.visual = trimesh.visual.TextureVisuals(
        uv=np.random.default_rng(0).random((len(box.vertices), 2)),
        material=trimesh.visual.material.PBRMaterial(name="pic", baseColorTexture=img, metallicFactor=0.0))
    path = tmp_path / "pic.glb"
    path.write_bytes(trimesh.Scene(box).export(file_type="glb"))
    doc = json.loads(path.read_bytes()[20:20 + int.from_bytes(path.read_bytes()[12:16], "little")])
    assert "bufferView" in doc["images"][0]  # embedded in the GLB's binary chunk
    m = load_scene(path).materials[0]
    assert m.name == "pic" and isinstance(m.diffuse_texture, Texture)
    expect = srgb_to_linear(np.asarray(img) / 255.0).astype(np.float32)
    np.testing.assert_array_equal(m.diffuse_texture.levels[0], expect)


def _obj_with_mtl(folder: Path, mtl_lines: list[str]) -> Path:
    (folder / "quad.obj").write_text("mtllib quad.mtl\nusemtl wood\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                                     "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    (folder / "quad.mtl").write_text("newmtl wood\n" + "\n".join(mtl_lines) + "\n")
    return folder / "quad.obj"


def test_obj_mtl_textures_and_bump_multiplier(tmp_path):
    Image.new("RGB", (4, 4), (200, 100, 50)).save(tmp_path / "wood.png")
    Image.new("RGB", (4, 4), (128, 128, 255)).save(tmp_path / "wood_n.png")
    obj = _obj_with_mtl(tmp_path, ["Kd 0.9 0.8 0.7", "Ks 0.1 0.1 0.1", "Ns 40", "map_Kd wood.png",
                                   "map_Bump -bm 0.5 wood_n.png"])
    m = load_scene(obj).materials[0]
    assert m.diffuse_texture == tmp_path / "wood.png" and m.normal_texture == tmp_path / "wood_n.png"
    assert m.normal_scale == 0.5 and m.shininess == 40.0
    g = render_gbuffer(load_scene(obj, resolution=(16, 16)), outputs=["albedo", "mask"])
    covered = g["mask"][..., 0] > 0
    expect = srgb_to_linear(np.array([200, 100, 50]) / 255.0) * [0.9, 0.8, 0.7]
    np.testing.assert_allclose(g["albedo"][covered], np.broadcast_to(expect, g["albedo"][covered].shape), rtol=1e-5)


def test_several_objects_with_different_materials(tmp_path):
    Image.new("RGB", (2, 2), (255, 0, 0)).save(tmp_path / "red.png")
    Image.new("RGB", (2, 2), (0, 0, 255)).save(tmp_path / "blue.png")
    doc = {"format": "rendergraph.scene", "version": 1,
           "camera": {"position": [0, 0, 6], "target": [0, 0, 0], "resolution": [48, 24]},
           "materials": [{"name": "r", "diffuse": 1, "diffuse_texture": "red.png"},
                         {"name": "b", "diffuse": 1, "diffuse_texture": "blue.png"},
                         {"name": "plain", "diffuse": [0, 1, 0]}],
           "objects": [{"primitive": "box", "size": 1.5, "material": "r", "transform": {"translate": [-2, 0, 0]}},
                       {"primitive": "box", "size": 1.5, "material": "b"},
                       {"primitive": "box", "size": 1.5, "material": "plain", "transform": {"translate": [2, 0, 0]}}]}
    (tmp_path / "s.json").write_text(json.dumps(doc))
    g = render_gbuffer(load_scene(tmp_path / "s.json"), outputs=["albedo", "object_id"])
    for obj, colour in enumerate(([1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0])):
        sel = g["object_id"][..., 0] == obj
        assert sel.sum() > 20
        np.testing.assert_allclose(g["albedo"][sel], np.broadcast_to(colour, g["albedo"][sel].shape), atol=1e-6)


def test_texture_content_enters_the_content_key(tmp_path):
    Image.new("RGB", (2, 2), (10, 20, 30)).save(tmp_path / "t.png")
    (tmp_path / "s.json").write_text(json.dumps({"format": "rendergraph.scene", "version": 1, "materials": [
        {"name": "m", "diffuse_texture": "t.png"}]}))
    before = load_scene(tmp_path / "s.json").content_key()
    Image.new("RGB", (2, 2), (10, 20, 31)).save(tmp_path / "t.png")
    assert load_scene(tmp_path / "s.json").content_key() != before
    # Decoded glTF textures are keyed by their bytes too.
    a = Texture.from_array(np.zeros((2, 2, 3)))
    b = Texture.from_array(np.ones((2, 2, 3)))
    cam = Camera(position=[0, 0, 1.0], target=[0, 0, 0.0])
    assert Scene(cam, materials=(Material("m", diffuse_texture=a),)).content_key() != \
        Scene(cam, materials=(Material("m", diffuse_texture=b),)).content_key()


# -- bad input -------------------------------------------------------------------------------


def _scene_with_textures(folder: Path, mode: str | None, textures: dict[str, str]) -> Path:
    doc = {"format": "rendergraph.scene", "version": 1, "lights": "default",
           "materials": [{"name": "wood", "diffuse": [0.6, 0.4, 0.2], **textures}],
           "objects": [{"primitive": "plane", "size": 2, "material": "wood"}]}
    if mode is not None:
        doc["missing_textures"] = mode
    (folder / "s.json").write_text(json.dumps(doc))
    return folder / "s.json"


def test_missing_texture_is_an_error_naming_file_and_material(tmp_path):
    path = _scene_with_textures(tmp_path, None, {"diffuse_texture": "gone.png"})
    with pytest.raises(SceneFileNotFoundError) as info:
        load_scene(path)
    msg = str(info.value)
    assert "materials[0] ('wood').diffuse_texture: texture 'gone.png' not found" in msg
    assert '"missing_textures": "flat"' in msg  # the way out is named


def test_missing_textures_flat_gives_one_warning_and_the_flat_colour(tmp_path):
    (tmp_path / "junk.png").write_bytes(b"not an image at all")
    path = _scene_with_textures(tmp_path, "flat", {"diffuse_texture": "gone.png", "normal_texture": "junk.png"})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = load_scene(path)
    ours = [w for w in caught if issubclass(w.category, TextureFallbackWarning)]
    assert len(ours) == 1 and len(caught) == 1
    text = str(ours[0].message)
    assert "2 textures could not be used" in text and "gone.png" in text and "junk.png" in text
    assert "('wood')" in text
    m = scene.materials[0]
    assert m.diffuse_texture is None and m.normal_texture is None
    g = render_gbuffer(scene.with_resolution(8, 8), outputs=["albedo", "mask"])
    covered = g["mask"][..., 0] > 0
    np.testing.assert_allclose(g["albedo"][covered], np.broadcast_to([0.6, 0.4, 0.2], g["albedo"][covered].shape),
                               rtol=1e-6)


def test_load_scene_argument_overrides_the_file(tmp_path):
    path = _scene_with_textures(tmp_path, "error", {"diffuse_texture": "gone.png"})
    with pytest.warns(TextureFallbackWarning):
        load_scene(path, missing_textures="flat")


def test_unreadable_texture_is_an_error_naming_file_and_material(tmp_path):
    (tmp_path / "junk.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    path = _scene_with_textures(tmp_path, None, {"normal_texture": "junk.png"})
    with pytest.raises(SceneError, match=r"materials\[0\] \('wood'\)\.normal_texture: cannot read texture "
                                         r"'junk.png' \("):
        load_scene(path)


def test_bad_missing_textures_value(tmp_path):
    path = _scene_with_textures(tmp_path, "ignore", {})
    with pytest.raises(SceneError, match='missing_textures: must be "error" or "flat", got "ignore"'):
        load_scene(path)


def test_mtl_unreadable_and_flat(tmp_path):
    # A model file opens as other viewers open it: a texture it cannot use is a warning,
    # and an error when asked for (--strict, missing_textures="error").
    (tmp_path / "wood.png").write_bytes(b"garbage")
    obj = _obj_with_mtl(tmp_path, ["Kd 0.5 0.5 0.5", "bump missing_n.png", "map_Kd wood.png"])
    with pytest.raises(SceneFileNotFoundError, match=r"quad.mtl: line 3: material 'wood': texture 'missing_n.png'"):
        load_scene(obj, missing_textures="error")
    obj = _obj_with_mtl(tmp_path, ["Kd 0.5 0.5 0.5", "map_Kd wood.png"])
    with pytest.raises(SceneError, match=r"quad.mtl: line 3: material 'wood': cannot read texture 'wood.png'"):
        load_scene(obj, missing_textures="error")
    for mode in ("flat", None):
        with pytest.warns(TextureFallbackWarning, match="1 texture could not be used"):
            scene = load_scene(obj, missing_textures=mode)
        assert scene.materials[0].diffuse_texture is None


@pytest.mark.parametrize("damage", ["delete", "garble"])
def test_gltf_missing_or_unreadable_image(tmp_path, damage):
    folder = tmp_path / "m"
    shutil.copytree(MODEL, folder)
    target = folder / "brick_normal.png"
    if damage == "delete":
        target.unlink()
    else:
        target.write_bytes(b"GIF89a garbage")
    with pytest.raises(SceneError) as info:
        load_scene(folder / "textured.gltf", missing_textures="error")
    msg = str(info.value)
    assert "materials[0] ('brick').normalTexture" in msg and "brick_normal.png" in msg
    assert isinstance(info.value, SceneFileNotFoundError) == (damage == "delete")
    for mode in ("flat", None):  # a model file's default: the flat colour, one warning
        with pytest.warns(TextureFallbackWarning) as record:
            scene = load_scene(folder / "textured.gltf", missing_textures=mode)
        assert len(record) == 1
        brick = next(m for m in scene.materials if m.name == "brick")
        assert brick.normal_texture is None and isinstance(brick.diffuse_texture, Texture)


def test_a_texture_deleted_after_loading_is_reported_at_render_time(tmp_path):
    Image.new("RGB", (2, 2)).save(tmp_path / "t.png")
    path = _scene_with_textures(tmp_path, None, {"diffuse_texture": "t.png"})
    scene = load_scene(path).with_resolution(8, 8)
    render_gbuffer(scene, outputs=["albedo"])  # the decoded texture is now in the process memo
    (tmp_path / "t.png").unlink()
    with pytest.raises(SceneFileNotFoundError, match="material 'wood': diffuse_texture '.*t.png' not found"):
        render_gbuffer(scene, outputs=["albedo"])
    assert render_gbuffer(scene, outputs=["depth"])["depth"].shape == (8, 8, 1)  # untouched channels still work
