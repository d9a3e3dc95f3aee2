"""``gbuffer``: rasterize the scene once into per-pixel geometry and material buffers.

The pure function :func:`render_gbuffer` does the work; :class:`GBufferPass` adapts it.
Every buffer is ``(H, W, C)``, row 0 at the top, pixel centres at +0.5; empty pixels hold
the documented background value (see docs/conventions.md).

Textured materials (``docs/materials.md``): the base-colour texture multiplies ``albedo``
and ``ambient``; the tangent-space normal map perturbs ``normal``, so every lighting and
stylized pass downstream sees it.  A scene without textures takes none of that path.
"""

from __future__ import annotations

from typing import Any, TYPE_CHECKING

import numpy as np

from .normal_map import tangent_frames
from .raster import rasterize
from .raster.gather import gather_per_face, interpolate_fast, surface_buffers
from .texture import sample, uv_footprint
from .transforms import transform_points

if TYPE_CHECKING:
    from collections.abc import Iterable

    from ..scene.model import Scene
    from ..scene.textures import Texture

GBUFFER_PORTS = ("position", "normal", "depth", "albedo", "ambient", "specular", "shininess", "object_id",
                 "material_id", "mask", "uv")
#: Outputs computed only when asked for by name (not part of the default set).
OPTIONAL_PORTS = ("tangent", "face_id")


def material_table(scene: Scene) -> dict[str, np.ndarray]:
    """Per-material Phong parameters: ``(M, 3)`` ambient/diffuse/specular, ``(M,)`` shininess."""
    mats = scene.materials
    diffuse = np.array([m.diffuse for m in mats], dtype=np.float64).reshape(-1, 3)
    ambient = np.array([m.diffuse if m.ambient is None else m.ambient for m in mats], dtype=np.float64).reshape(-1, 3)
    return {
        "diffuse": diffuse,
        "ambient": ambient,
        "specular": np.array([m.specular for m in mats], dtype=np.float64).reshape(-1, 3),
        "shininess": np.array([m.shininess for m in mats], dtype=np.float64),
    }


def _sample_per_pixel(textures: tuple[Texture, ...], face_texture: np.ndarray, fid: np.ndarray, uv: np.ndarray,
                      duv: np.ndarray, fill: float) -> np.ndarray:
    """``(H, W, 3) float32``: each pixel's face texture sampled trilinearly; ``fill`` where it has none."""
    h, w = fid.shape
    select = gather_per_face(fid, np.arange(len(face_texture)), face_texture, fill=-1, dtype=np.int32)[..., 0]
    out = np.full((h, w, 3), fill, dtype=np.float32)
    for t in np.unique(face_texture[face_texture >= 0]):
        sample(textures[int(t)], uv, duv=duv, select=select, which=int(t), out=out)
    return out


def render_gbuffer(scene: Scene, *, outputs: Iterable[str] = GBUFFER_PORTS, cull: str = "none",
                   two_sided: bool = True) -> dict[str, np.ndarray]:
    """Rasterize ``scene`` from its camera into the requested G-buffer channels.

    Args:
        scene: the scene; its camera sets the view, projection and resolution, and its
            window (:attr:`~rendergraph.scene.model.Camera.window`) which pixels are rendered.
        outputs: which of :data:`GBUFFER_PORTS` to compute.
        cull: ``"none"`` (default: every face is drawn, so an open mesh shows its inside
            rather than a hole), ``"back"`` or ``"front"`` (see
            :func:`rendergraph.render.raster.rasterize`).
        two_sided: where a back face is visible (open meshes), flip its normal to face the
            camera so it is lit like the front side.

    Returns:
        A dict with the requested entries, each ``(H, W, C)`` (the window's size when the
        camera has one):

        * ``position`` float32x3, view space; 0 where empty.
        * ``normal`` float32x3, view space, unit length (interpolated vertex normals,
          renormalized; the face's geometric normal where they cancel); 0 where empty.
        * ``depth`` float32x1, linear view depth ``-z_view`` > 0; ``+inf`` where empty.
        * ``albedo``, ``ambient``, ``specular`` float32x3 linear reflectances; 0 where empty.
        * ``shininess`` float32x1 Phong exponent; 0 where empty.
        * ``object_id``, ``material_id`` int32x1 indices into the scene; -1 where empty.
        * ``mask`` float32x1, 1 where covered, 0 where empty.
        * ``uv`` float32x2 texture coordinates; 0 where empty or the object has none.
        * ``tangent`` (only when asked for) float32x4, view space: unit tangent of the
          interpolated (unperturbed) frame, perpendicular to the shading normal, and the
          handedness w = +-1 (MikkTSpace, :mod:`rendergraph.scene.tangents`); 0 where empty.
        * ``face_id`` (only when asked for) int32x1: the index into ``scene.geometry().faces``
          of the face seen at the pixel centre; -1 where empty.  The ray-traced passes use it
          to recompute each surface point in float64 on its triangle.

        Where a material has a base-colour texture (and the object has uv), ``albedo`` and
        ``ambient`` are multiplied by its trilinear sample; where it has a normal map,
        ``normal`` is perturbed by it (``docs/materials.md``).
    """
    want = set(outputs)
    unknown = want - set(GBUFFER_PORTS) - set(OPTIONAL_PORTS)
    if unknown:
        raise ValueError(f"unknown G-buffer outputs {sorted(unknown)}")
    cam = scene.camera
    geo = scene.geometry()
    h, w = cam.height, cam.width
    view = cam.view_matrix()
    proj = cam.projection_matrix()
    pos_view = transform_points(view, geo.positions)[:, :3]
    clip = transform_points(proj, pos_view)
    # A window (a screen tile) rasterizes and gathers only its pixels, each at its place in the
    # whole image: the result is bit for bit the crop of the whole image's buffers.
    win = cam.window
    frags = rasterize(clip, geo.faces, w, h, cull=cull, window=win)
    frame = None if win is None else (win[0], win[1], w, h)
    fid, bary, faces = frags.face_id, frags.bary, geo.faces
    out: dict[str, np.ndarray] = {}

    # The scene decodes its materials' textures (rendergraph.scene.textures.material_textures);
    # this module only samples them.
    tex = scene.material_textures() if want & {"albedo", "ambient", "normal"} else None
    base_on = tex is not None and bool(want & {"albedo", "ambient"}) and bool((tex.base >= 0).any())
    nmap_on = tex is not None and "normal" in want and bool((tex.normal >= 0).any())
    uvp = duv = None
    if base_on or nmap_on:
        textured = geo.face_has_uv & ((tex.base >= 0) | (tex.normal >= 0))[geo.face_material]
        uvp, duv = uv_footprint(fid, bary, faces, geo.uv, clip, w, h, face_select=textured)

    # Geometry, coverage and material channels in one sweep (raster/gather.surface_buffers); a
    # normal map or the tangent output then needs the unperturbed normal and the positions.
    frames_on = nmap_on or "tangent" in want
    table = material_table(scene)
    # When no material sets its own ambient colour, the ambient buffer *is* the albedo: hand
    # out the same read-only array instead of writing 12 more bytes per pixel.
    alias_ambient = "ambient" in want and "albedo" in want and np.array_equal(table["ambient"], table["diffuse"])
    swept = want & {"normal", "position", "depth", "mask", "albedo", "specular", "shininess", "ambient"}
    if alias_ambient:
        swept.discard("ambient")
    if frames_on:
        swept |= {"normal", "position"}
    columns = np.concatenate([table["diffuse"], table["specular"], table["shininess"][:, None], table["ambient"]],
                             axis=1)
    # The view matrix is rigid, so normals transform by its rotation (its own inverse transpose).
    buffers = surface_buffers(fid, bary, faces, geo.normals @ view[:3, :3].T, pos_view, proj, geo.face_material,
                              columns, swept, two_sided=two_sided, window=frame)
    if frames_on:
        normal, position = buffers["normal"], buffers["position"]
        kw: dict[str, Any] = {}
        if nmap_on:
            face_nmap = np.where(geo.face_has_uv, tex.normal[geo.face_material], -1)
            kw = {"normal_map": _sample_per_pixel(tex.textures, face_nmap, fid, uvp, duv, 0.5),
                  "face_normal_map": face_nmap >= 0, "face_scale": tex.normal_scale[geo.face_material]}
        corner = geo.corner_tangents
        corner_view = np.concatenate([corner[..., :3] @ view[:3, :3].T, corner[..., 3:]], axis=-1)
        frames = tangent_frames(fid, bary, faces, corner_view, pos_view, normal, two_sided=two_sided,
                                outputs=tuple(k for k in ("normal", "tangent") if k in want and
                                              (k == "tangent" or nmap_on)), **kw)
        buffers["normal"] = frames.get("normal", normal)
        if "tangent" in want:
            out["tangent"] = frames["tangent"]
    for port in ("position", "normal", "depth", "albedo", "ambient", "specular", "shininess", "mask"):
        if port in want and port in buffers:
            out[port] = buffers[port]
    if base_on:
        face_base = np.where(geo.face_has_uv, tex.base[geo.face_material], -1)
        factor = _sample_per_pixel(tex.textures, face_base, fid, uvp, duv, 1.0)
        for port in ("albedo", "ambient"):
            if port in out:
                out[port] *= factor
    if alias_ambient:
        out["ambient"] = out["albedo"]
    if "material_id" in want:
        out["material_id"] = gather_per_face(fid, geo.face_material, np.arange(len(scene.materials)), fill=-1,
                                             dtype=np.int32)
    if "object_id" in want:
        out["object_id"] = gather_per_face(fid, geo.face_object, np.arange(len(scene.objects)), fill=-1,
                                           dtype=np.int32)
    if "face_id" in want:
        out["face_id"] = np.ascontiguousarray(fid[..., None], dtype=np.int32)
    if "uv" in want:
        out["uv"] = interpolate_fast(geo.uv, faces, fid, bary)
    return out
