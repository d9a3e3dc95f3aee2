"""``raytraced_shadow``: ground-truth visibility of one light, one shadow ray per G-buffer pixel.

Same inputs as ``shadow`` minus the map, same output (``float32x1 visibility``), same rules:
1 where empty, 0 where the shading normal faces away from the light (``N.L <= 0``), else 0 or
1 as the ray from the receiver toward the light is blocked or not.  The ray starts at the
receiver moved along its normal by ``offset`` times the scene's bounding radius (so the
default holds at any scene scale); a directional light's ray is unbounded along
``-direction``, a point or spot light's stops at the light.  (A spot light's cone is not
visibility: it is applied by the shading passes.)

Rays are cast by :func:`rendergraph.render.raytrace.cast_any_hit`, the caster ray-traced AO shares:
``engine="numba"`` (default: a float64 BVH, numpy and numba only) or ``"embree"`` (float32,
needs the optional ``embreex`` package).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import ParameterError
from .raytrace import ENGINES, cast_any_hit
from .shadow_map import shadow_light
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..scene.model import Scene


#: Shadow rays cast per call of the caster: a chunk is ~0.1 s, the step :func:`raytraced_visibility`
#: reports its progress by.
RAYS_PER_CHUNK = 1 << 18


def raytraced_visibility(scene: Scene, position: np.ndarray, normal: np.ndarray, light: int = 0, *,
                         mask: np.ndarray | None = None, offset: float = 1e-4, engine: str = "numba",
                         progress: Callable[[int, int], None] | None = None) -> np.ndarray:
    """Ray-traced visibility of the ``light``-th shadow-casting light at every G-buffer pixel.

    Args:
        scene: the scene; its camera made the G-buffer and all of its objects occlude.
        position: ``(H, W, 3) float32`` view-space positions.
        normal: ``(H, W, 3) float32`` view-space normals, unit where covered, 0 where empty.
        light: index among the scene's shadow-casting lights.
        mask: ``(H, W, 1)`` coverage; 0 marks empty pixels.  Default: zero normals are empty.
        offset: ray origins move along the normal by this fraction of the scene's bounding
            radius (half the diagonal of ``scene.bounds()``).
        engine: a :data:`rendergraph.render.raytrace.ENGINES` name, ``"numba"`` or ``"embree"``.
        progress: called as ``progress(done, total)`` with the shadow rays cast so far, after
            each chunk of :data:`RAYS_PER_CHUNK` (the rays are independent: chunking changes
            no result).

    Returns:
        ``(H, W, 1) float32`` of 0 and 1; 1 where empty, 0 where ``N.L <= 0``.
    """
    if engine not in ENGINES:
        raise ParameterError(f"engine must be one of {ENGINES}, got {engine!r}", param="engine")
    lt = shadow_light(scene, light)
    view = scene.camera.view_matrix()
    rot_t = view[:3, :3].T  # view -> world rotation (the view matrix is rigid)
    h, w = normal.shape[:2]
    n = normal.reshape(-1, 3).astype(np.float64)
    nl = np.linalg.norm(n, axis=1)
    covered = nl > 0.0
    if mask is not None:
        covered &= mask.reshape(-1) > 0.0
    vis = np.ones(h * w, dtype=np.float32)
    idx = np.flatnonzero(covered)
    n_w = (n[idx] / nl[idx, None]) @ rot_t.T
    p_w = (position.reshape(-1, 3)[idx].astype(np.float64) - view[:3, 3]) @ rot_t.T
    if lt.kind == "directional":
        to_light = np.broadcast_to(-np.asarray(lt.direction, dtype=np.float64), p_w.shape)
        dist = np.full(len(idx), np.inf)
    else:
        to_light = np.asarray(lt.position, dtype=np.float64) - p_w
        dist = np.linalg.norm(to_light, axis=1)
        ok = dist > 0.0
        to_light = np.divide(to_light, dist[:, None], out=np.zeros_like(to_light), where=ok[:, None])
        idx, n_w, p_w, to_light, dist = idx[ok], n_w[ok], p_w[ok], to_light[ok], dist[ok]  # on the light: lit
    ndotl = np.sum(n_w * to_light, axis=1)
    facing = ndotl > 0.0
    vis[idx[~facing]] = 0.0
    idx, n_w, p_w, to_light, dist = idx[facing], n_w[facing], p_w[facing], to_light[facing], dist[facing]
    bounds = scene.bounds()
    radius = 0.5 * float(np.linalg.norm(bounds[1] - bounds[0]))
    eps = offset * (radius if radius > 0.0 else 1.0)
    origins = p_w + eps * n_w
    if lt.kind != "directional":
        dist = np.linalg.norm(np.asarray(lt.position, dtype=np.float64) - origins, axis=1)
    geometry = scene.geometry()
    blocked = np.zeros(len(idx), dtype=bool)
    for s in range(0, len(idx), RAYS_PER_CHUNK):
        e = min(len(idx), s + RAYS_PER_CHUNK)
        blocked[s:e] = cast_any_hit(geometry, origins[s:e], to_light[s:e], dist[s:e], engine=engine)
        if progress is not None:
            progress(e, len(idx))
    vis[idx[blocked]] = 0.0
    return vis.reshape(h, w, 1)
