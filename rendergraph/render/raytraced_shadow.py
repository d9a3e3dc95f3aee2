"""``raytraced_shadow``: ground-truth visibility of one light, one shadow ray per G-buffer pixel.

Same inputs as ``shadow`` minus the map, same output (``float32x1 visibility``), same rules:
1 where empty, 0 where the shading normal faces away from the light (``N.L <= 0``, the test
phong's diffuse term makes), else 0 or 1 as the ray from the receiver toward the light is
blocked or not.  A directional light's ray is unbounded along ``-direction``, a point or spot
light's stops at the light.  (A spot light's cone is not visibility: it is applied by the
shading passes.)

The ray starts off the receiver by an amount that does not grow with the scene
(:func:`rendergraph.render.raytrace.ray_starts`): with the G-buffer's ``face_id``, the
receiver is recomputed in float64 on its triangle, lifted to the smooth surface its vertex
normals describe where the mesh is convex, and moved a few float64 ulps of its own magnitude
along the triangle's *geometric* normal, on the camera's side.  The lift is what keeps a
coarse mesh's terminator lit where ``N.L > 0`` by the shading normal but the light lies just
below the flat triangle's plane (a ray from the flat triangle would meet it).  Without
``face_id``: along the shading normal by 8 float32 ulps of its view position (the G-buffer's
rounding), no lift.  ``extra_offset`` adds a length of the user's choice.

Rays are cast by :func:`rendergraph.render.raytrace.cast_any_hit`, the caster ray-traced AO shares:
``engine="numba"`` (default: a float64 BVH, numpy and numba only) or ``"embree"`` (float32,
needs the optional ``embreex`` package, and adds
:data:`~rendergraph.render.raytrace.EMBREE_EPSILON` of the scene's diagonal to the offset).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import ParameterError
from .raytrace import ENGINES, cast_any_hit, ray_starts
from .raytraced_ao import covered_face_ids
from .shadow_map import shadow_light
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..scene.model import Scene


#: Shadow rays cast per call of the caster: a chunk is ~0.1 s, the step :func:`raytraced_visibility`
#: reports its progress by.
RAYS_PER_CHUNK = 1 << 18


def raytraced_visibility(scene: Scene, position: np.ndarray, normal: np.ndarray, light: int = 0, *,
                         mask: np.ndarray | None = None, face_id: np.ndarray | None = None, extra_offset: float = 0.0,
                         engine: str = "numba",
                         progress: Callable[[int, int], None] | None = None) -> np.ndarray:
    """Ray-traced visibility of the ``light``-th shadow-casting light at every G-buffer pixel.

    Args:
        scene: the scene; its camera made the G-buffer and all of its objects occlude.
        position: ``(H, W, 3) float32`` view-space positions.
        normal: ``(H, W, 3) float32`` view-space normals, unit where covered, 0 where empty.
        light: index among the scene's shadow-casting lights.
        mask: ``(H, W, 1)`` coverage; 0 marks empty pixels.  Default: zero normals are empty.
        face_id: optional ``(H, W, 1) int32`` the G-buffer's face ids: exact ray origins off
            the faces' geometric normals (module docstring).
        extra_offset: extra ray origin offset off the surface, scene units, ``>= 0``.
        engine: a :data:`rendergraph.render.raytrace.ENGINES` name, ``"numba"`` or ``"embree"``.
        progress: called as ``progress(done, total)`` with the shadow rays cast so far, after
            each chunk of :data:`RAYS_PER_CHUNK` (the rays are independent: chunking changes
            no result).

    Returns:
        ``(H, W, 1) float32`` of 0 and 1; 1 where empty, 0 where ``N.L <= 0``.
    """
    if engine not in ENGINES:
        raise ParameterError(f"engine must be one of {ENGINES}, got {engine!r}", param="engine")
    if not (np.isfinite(extra_offset) and extra_offset >= 0):
        raise ParameterError(f"extra_offset must be a finite number >= 0, got {extra_offset}", param="extra_offset")
    lt = shadow_light(scene, light)
    h, w = normal.shape[:2]
    covered = np.any(normal != 0, axis=-1)
    if mask is not None:
        covered &= mask[..., 0] > 0.0
    vis = np.ones((h, w), dtype=np.float32)
    ii, jj = np.nonzero(covered)
    if len(ii) == 0:
        return vis[..., None]
    geo = scene.geometry()
    fid = None if face_id is None else covered_face_ids(face_id, ii, jj, (h, w), geo.n_faces, "raytraced_shadow")
    starts = ray_starts(geo, scene.camera.view_matrix(), position[ii, jj], normal[ii, jj], fid, bias=extra_offset,
                        engine=engine)
    o, n_w = starts.origins, starts.shading_normals
    if lt.kind == "directional":
        to_light = np.broadcast_to(-np.asarray(lt.direction, dtype=np.float64), o.shape)
        dist = np.full(len(o), np.inf)
        lit_anyway = np.zeros(len(o), dtype=bool)
    else:
        to_light = np.asarray(lt.position, dtype=np.float64) - o
        dist = np.linalg.norm(to_light, axis=1)
        lit_anyway = ~(dist > 0.0)  # an origin on the light: lit
        to_light = np.divide(to_light, dist[:, None], out=np.zeros_like(to_light), where=~lit_anyway[:, None])
    facing = (np.sum(n_w * to_light, axis=1) > 0.0) & ~lit_anyway
    blocked = np.zeros(len(o), dtype=bool)
    cast = np.flatnonzero(facing)
    for s in range(0, len(cast), RAYS_PER_CHUNK):
        k = cast[s:s + RAYS_PER_CHUNK]
        blocked[k] = cast_any_hit(geo, o[k], to_light[k], dist[k], engine=engine)
        if progress is not None:
            progress(s + len(k), len(cast))
    vis[ii, jj] = np.where(lit_anyway, 1.0, np.where(facing & ~blocked, 1.0, 0.0))
    return vis[..., None]
