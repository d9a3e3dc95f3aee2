"""Fitting a shadow map's projection: to what the camera sees, or to the whole scene.

``fit="camera"`` (the default of :func:`rendergraph.render.shadow_map.render_shadow_map`): the
*receivers* are the scene's triangles clipped to the camera's view frustum, the *casters*
whatever lies between them and the light.  One shadow map fitted to all of the geometry
spends its texels on ground the camera never sees: with a box on a 1e4-unit ground a 2048
map has a texel of 5 units and the box's shadow is gone.  ``fit="scene"`` keeps that rule.

* **Directional** lights: the orthographic box is the light-space bounds of the receivers,
  turned about the light's axis (in whole degrees) to the smallest bounding square, padded by
  :data:`EDGE_TEXELS` texels, and reaching toward the light to the nearest caster over that
  square (the casters clipped to its four sides).
* **Point** lights: one perspective frustum toward the centre of the receivers' bounds whose
  field of view encloses them; its near plane is in front of every caster inside it.
* **Spot** lights: the same along the spot's axis, no wider than its cone.

:func:`auto_resolution` picks the texel count from the receivers' screen footprint.

The clipping is Sutherland-Hodgman in numba, per triangle, reduced on the fly (a bound, an
area), so a million-triangle scene is fitted without materializing its clipped polygons;
only the few triangles that cross the camera's frustum are clipped into arrays.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from .parallel import for_blocks
from .transforms import look_at, orthographic, perspective

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from ..scene.model import Scene

#: Padding of a directional map's box on each side, in texels: the widest PCF kernel
#: (:data:`rendergraph.render.shadow.MAX_PCF`) centred on a receiver at the very edge of the
#: receivers then reads only texels of the map.
EDGE_TEXELS = 5
#: Widest field of view of a point light's single frustum, in degrees (``tan(75) = 3.7``: wider
#: frusta spend almost every texel on the periphery).
MAX_POINT_FOV_DEG = 150.0
#: Depth padding of a directional box: this fraction of its largest extent on each end.
DEPTH_MARGIN = 0.01
FITS = ("camera", "scene")
#: ``resolution`` value that asks for :func:`auto_resolution`.
AUTO = 0
#: Bounds of an automatic resolution, texels per side.
AUTO_MIN, AUTO_MAX = 256, 8192
#: Texels per pixel, along each axis, that :func:`auto_resolution` aims for on average: the knee
#: of map time against misclassification on the teapot and the bunny at 256^2 and 512^2
#: (docs/shadows.md); 1 costs about twice the error of 2048, 2 about 1.3x at a fifth of the time.
AUTO_TEXELS_PER_PIXEL = 2.0
_CHUNK = 4096  # faces per work item (each allocates its two clipping buffers)
_STATE_INSIDE, _STATE_CUT, _STATE_OUT = 0, 1, 2


def _apply(m: NDArray[np.float64], points: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(N, 4)`` homogeneous ``m @ (p, 1)``, elementwise: a BLAS matmul of a thin ``(N, 3)``
    array costs tens of milliseconds on a loaded machine, this a few."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    m = np.asarray(m, dtype=np.float64)
    return p[:, 0:1] * m[:, 0] + p[:, 1:2] * m[:, 1] + p[:, 2:3] * m[:, 2] + m[:, 3]


def _scale(points: NDArray[np.float64]) -> float:
    """A length for floors and margins: the largest absolute coordinate, 1 for an empty set."""
    s = float(np.abs(points).max()) if points.size else 0.0
    return s if s > 0.0 else 1.0


def _hull_candidates(xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Drop points strictly inside the octagon of the 8 extreme points (Akl-Toussaint): what is
    left contains the 2-D convex hull, which alone decides a rotated bounding box."""
    dirs = np.array([[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1]], dtype=np.float64)
    octagon = xy[np.argmax(xy @ dirs.T, axis=0)]  # counter-clockwise
    keep = np.zeros(len(xy), dtype=bool)
    for a, b in zip(octagon, np.roll(octagon, -1, axis=0)):
        e = b - a
        if not (e != 0.0).any():
            continue  # two directions share an extreme point
        keep |= (e[0] * (xy[:, 1] - a[1]) - e[1] * (xy[:, 0] - a[0])) <= 0.0
    return xy[keep | (len(xy) <= 8)]


def _best_rotation(xy: NDArray[np.float64]) -> float:
    """The angle (radians, whole degrees in [0, 90)) that turns ``(N, 2)`` points into the
    smallest axis-aligned bounding square."""
    pts = _hull_candidates(xy)
    ang = np.radians(np.arange(90.0))
    c, s = np.cos(ang), np.sin(ang)
    xr, yr = pts @ np.stack([c, s]), pts @ np.stack([-s, c])
    side = np.maximum(xr.max(axis=0) - xr.min(axis=0), yr.max(axis=0) - yr.min(axis=0))
    return float(ang[int(np.argmin(side))])


# -- clipping triangles to convex regions (numba) ---------------------------------------------


@njit(cache=True, inline="always")
def _plane_dist(planes, q, x, y, z):  # pragma: no cover - compiled
    return planes[q, 0] * x + planes[q, 1] * y + planes[q, 2] * z + planes[q, 3]


@njit(cache=True, inline="always")
def _state(pos, faces, f, planes):  # pragma: no cover - compiled
    """Whether face ``f`` is inside every plane, crosses one, or lies wholly outside one."""
    inside_all = True
    for q in range(planes.shape[0]):
        n_in = 0
        for k in range(3):
            v = faces[f, k]
            if _plane_dist(planes, q, pos[v, 0], pos[v, 1], pos[v, 2]) >= 0.0:
                n_in += 1
        if n_in == 0:
            return _STATE_OUT
        if n_in < 3:
            inside_all = False
    return _STATE_INSIDE if inside_all else _STATE_CUT


@njit(cache=True, inline="always")
def _clip_face(pos, faces, f, planes, a, b):  # pragma: no cover - compiled
    """Sutherland-Hodgman of face ``f`` against every plane; the polygon ends in ``a[:n]``.

    An edge's crossing is computed from its inside end toward its outside one (as the
    rasterizer's clipper does), so neighbours get the same new vertex.  ``a`` and ``b`` need
    ``3 + len(planes)`` rows.
    """
    for k in range(3):
        v = faces[f, k]
        a[k, 0], a[k, 1], a[k, 2] = pos[v, 0], pos[v, 1], pos[v, 2]
    n = 3
    for q in range(planes.shape[0]):
        m = 0
        for i in range(n):
            j = i + 1 if i + 1 < n else 0
            di = _plane_dist(planes, q, a[i, 0], a[i, 1], a[i, 2])
            dj = _plane_dist(planes, q, a[j, 0], a[j, 1], a[j, 2])
            if di >= 0.0:
                b[m, 0], b[m, 1], b[m, 2] = a[i, 0], a[i, 1], a[i, 2]
                m += 1
            if (di >= 0.0) != (dj >= 0.0):
                if di >= 0.0:
                    s = di / (di - dj)
                    for c in range(3):
                        b[m, c] = a[i, c] + s * (a[j, c] - a[i, c])
                else:
                    s = dj / (dj - di)
                    for c in range(3):
                        b[m, c] = a[j, c] + s * (a[i, c] - a[j, c])
                m += 1
        for i in range(m):
            a[i, 0], a[i, 1], a[i, 2] = b[i, 0], b[i, 1], b[i, 2]
        n = m
        if n < 3:
            return 0
    return n


@njit(cache=True, nogil=True, error_model="numpy")
def _face_states(r0, r1, pos, faces, planes, out):  # pragma: no cover - compiled
    for f in range(r0, r1):
        out[f] = _state(pos, faces, f, planes)


@njit(cache=True, nogil=True, error_model="numpy")
def _clip_faces(r0, r1, pos, faces, which, planes, polys, counts):  # pragma: no cover - compiled
    n = which.shape[0]
    for c in range(r0, r1):
        b = np.empty((3 + planes.shape[0], 3))
        for k in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            counts[k] = _clip_face(pos, faces, which[k], planes, polys[k], b)


@njit(cache=True, nogil=True, error_model="numpy")
def _clipped_max(r0, r1, pos, faces, planes, row, out):  # pragma: no cover - compiled
    """``out[f]``: the largest ``row . (p, 1)`` over the part of face ``f`` inside the planes
    (``-inf`` where nothing is)."""
    n = faces.shape[0]
    for c in range(r0, r1):
        a = np.empty((3 + planes.shape[0], 3))
        b = np.empty((3 + planes.shape[0], 3))
        for f in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            st = _state(pos, faces, f, planes)
            best = -np.inf
            if st == _STATE_INSIDE:
                for k in range(3):
                    v = faces[f, k]
                    best = max(best, row[0] * pos[v, 0] + row[1] * pos[v, 1] + row[2] * pos[v, 2] + row[3])
            elif st == _STATE_CUT:
                m = _clip_face(pos, faces, f, planes, a, b)
                for k in range(m):
                    best = max(best, row[0] * a[k, 0] + row[1] * a[k, 1] + row[2] * a[k, 2] + row[3])
            out[f] = best


@njit(cache=True, inline="always")
def _projected_area(a, m, mat, sx, sy):  # pragma: no cover - compiled
    """Area of polygon ``a[:m]`` after ``mat`` and the perspective divide, scaled by ``sx, sy``;
    -1 when a vertex has ``w <= 0``."""
    acc = 0.0
    x0 = y0 = px = py = 0.0
    for k in range(m + 1):
        i = k if k < m else 0
        x, y, z = a[i, 0], a[i, 1], a[i, 2]
        w = mat[3, 0] * x + mat[3, 1] * y + mat[3, 2] * z + mat[3, 3]
        if not w > 0.0:
            return -1.0
        u = (mat[0, 0] * x + mat[0, 1] * y + mat[0, 2] * z + mat[0, 3]) / w * sx
        v = (mat[1, 0] * x + mat[1, 1] * y + mat[1, 2] * z + mat[1, 3]) / w * sy
        if k == 0:
            x0, y0 = u, v
        else:
            acc += px * v - py * u
        px, py = u, v
    return 0.5 * abs(acc)


@njit(cache=True, nogil=True, error_model="numpy")
def _lit_areas(r0, r1, pos, faces, planes, cam, light, eye, light_vec, point_light, sx, sy, out_s,
               out_m):  # pragma: no cover - compiled
    """Per face: screen area (pixels) and light-map NDC area of its part inside the camera's
    frustum, where its lit side faces the camera (0 elsewhere)."""
    n = faces.shape[0]
    for c in range(r0, r1):
        a = np.empty((3 + planes.shape[0], 3))
        b = np.empty((3 + planes.shape[0], 3))
        for f in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            out_s[f] = 0.0
            out_m[f] = 0.0
            i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
            e1x, e1y, e1z = pos[i1, 0] - pos[i0, 0], pos[i1, 1] - pos[i0, 1], pos[i1, 2] - pos[i0, 2]
            e2x, e2y, e2z = pos[i2, 0] - pos[i0, 0], pos[i2, 1] - pos[i0, 1], pos[i2, 2] - pos[i0, 2]
            nx, ny, nz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
            to_eye = nx * (eye[0] - pos[i0, 0]) + ny * (eye[1] - pos[i0, 1]) + nz * (eye[2] - pos[i0, 2])
            if point_light:
                to_light = (nx * (light_vec[0] - pos[i0, 0]) + ny * (light_vec[1] - pos[i0, 1])
                            + nz * (light_vec[2] - pos[i0, 2]))
            else:
                to_light = -(nx * light_vec[0] + ny * light_vec[1] + nz * light_vec[2])
            if not to_eye * to_light > 0.0:  # its lit side is not the side the camera sees
                continue
            st = _state(pos, faces, f, planes)
            if st == _STATE_OUT:
                continue
            if st == _STATE_INSIDE:
                for k in range(3):
                    v = faces[f, k]
                    a[k, 0], a[k, 1], a[k, 2] = pos[v, 0], pos[v, 1], pos[v, 2]
                m = 3
            else:
                m = _clip_face(pos, faces, f, planes, a, b)
                if m < 3:
                    continue
            area_s = _projected_area(a, m, cam, sx, sy)
            area_m = _projected_area(a, m, light, 1.0, 1.0)
            if area_s > 0.0 and area_m > 0.0:
                out_s[f] = area_s
                out_m[f] = area_m


def frustum_planes(world_to_clip: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(6, 4)`` world-space planes of an OpenGL view volume ``-w <= x, y, z <= w``, inside >= 0."""
    m = np.asarray(world_to_clip, dtype=np.float64)
    return np.ascontiguousarray(np.stack([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], m[3] + m[2],
                                          m[3] - m[2]]))


def _mesh(positions: NDArray, faces: NDArray) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    return (np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(faces, dtype=np.int64).reshape(-1, 3))


def points_inside(positions: NDArray, faces: NDArray, planes: NDArray) -> NDArray[np.float64]:
    """``(N, 3)`` the vertices of the triangles' parts inside every plane (``c . (p, 1) >= 0``):
    a mesh vertex of a wholly inside triangle once, plus the clipped polygons' vertices."""
    pos, f = _mesh(positions, faces)
    pl = np.ascontiguousarray(planes, dtype=np.float64).reshape(-1, 4)
    state = np.empty(len(f), dtype=np.int8)
    for_blocks(_face_states, len(f), pos, f, pl, state, block=1 << 14)
    used = np.zeros(len(pos), dtype=bool)
    used[f[state == _STATE_INSIDE].reshape(-1)] = True
    cut = np.flatnonzero(state == _STATE_CUT)
    polys = np.empty((len(cut), 3 + len(pl), 3))
    counts = np.empty(len(cut), dtype=np.int64)
    for_blocks(_clip_faces, -(-len(cut) // _CHUNK), pos, f, cut, pl, polys, counts)
    alive = np.arange(polys.shape[1])[None, :] < counts[:, None]
    return np.concatenate([pos[used], polys[alive]])


def clipped_max(positions: NDArray, faces: NDArray, planes: NDArray, row: NDArray) -> float:
    """The largest ``row . (p, 1)`` over the triangles' parts inside every plane; ``-inf`` if none."""
    pos, f = _mesh(positions, faces)
    if len(f) == 0:
        return -math.inf
    out = np.empty(len(f))
    for_blocks(_clipped_max, -(-len(f) // _CHUNK), pos, f,
               np.ascontiguousarray(planes, dtype=np.float64).reshape(-1, 4),
               np.ascontiguousarray(row, dtype=np.float64), out)
    return float(out.max())


def camera_receivers(scene: Scene) -> NDArray[np.float64]:
    """``(N, 3)`` world points bounding what the camera can see: the scene's triangles clipped
    to its view frustum (near to far)."""
    geo = scene.geometry()
    return points_inside(geo.positions, geo.faces, frustum_planes(scene.camera.world_to_clip()))


def auto_resolution(scene: Scene, view: NDArray[np.float64], projection: NDArray[np.float64],
                    light_vector: NDArray[np.float64], kind: str) -> int:
    """Texels per side giving the light-facing receivers the camera sees about
    :data:`AUTO_TEXELS_PER_PIXEL` texel per pixel along each axis, on average.

    Each triangle's part inside the camera's frustum, where its lit side is the side the
    camera sees (elsewhere it is in its own shadow and needs no map), has a screen area
    ``A_s`` (pixels) and an area ``A_m`` in the map's NDC square (``[-1, 1]^2`` holds ``R^2``
    texels).  ``R = 2 k sqrt(sum A_s / sum A_m)`` makes the map's texel density the pixels'
    over those receivers, rounded up to a multiple of 64 within ``[AUTO_MIN, AUTO_MAX]``.
    Hidden receivers count too (the camera's depth is not known here), so it leans high.
    """
    cam = scene.camera
    pos, f = _mesh(scene.geometry().positions, scene.geometry().faces)
    if len(f) == 0:
        return AUTO_MIN
    out_s, out_m = np.empty(len(f)), np.empty(len(f))
    for_blocks(_lit_areas, -(-len(f) // _CHUNK), pos, f, frustum_planes(cam.world_to_clip()),
               np.ascontiguousarray(cam.world_to_clip()), np.ascontiguousarray(projection @ view),
               np.ascontiguousarray(cam.position, dtype=np.float64),
               np.ascontiguousarray(light_vector, dtype=np.float64), kind != "directional", 0.5 * cam.width, 0.5 * cam.height, out_s, out_m)
    a_s, a_m = float(out_s.sum()), float(out_m.sum())
    if not (a_s > 0.0 and a_m > 0.0):
        return AUTO_MIN
    r = 2.0 * AUTO_TEXELS_PER_PIXEL * math.sqrt(a_s / a_m)
    return int(min(max(64 * math.ceil(r / 64.0), AUTO_MIN), AUTO_MAX))


# -- fits ---------------------------------------------------------------------------------------


def directional_frame(direction: NDArray[np.float64], positions: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """A sun's light frame turned to the points' smallest bounding square, and their bounds in it.

    Returns ``(rot, lo, hi)``: the ``(4, 4)`` rigid world-to-light rotation (the light looks
    down its -Z) and the ``(3,)`` light-space bounds of the points (a single origin point
    when there are none).  The costly part of :func:`fit_directional`, independent of the
    resolution, so an automatic resolution can reuse it.
    """
    d = np.asarray(direction, dtype=np.float64)
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        pts = np.zeros((1, 3))
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    rot = look_at(centre - d / np.linalg.norm(d), centre, (0.0, 1.0, 0.0))
    # Turn the map about the light's axis so the receivers' outline fills the square best.
    q = _apply(rot, pts)[:, :3]
    a = _best_rotation(q[:, :2])
    spin = np.eye(4)
    spin[:2, :2] = [[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]]
    c, s = math.cos(a), math.sin(a)
    qx, qy = c * q[:, 0] + s * q[:, 1], -s * q[:, 0] + c * q[:, 1]
    lo = np.array([qx.min(), qy.min(), q[:, 2].min()])
    hi = np.array([qx.max(), qy.max(), q[:, 2].max()])
    return spin @ rot, lo, hi


def fit_directional(direction: NDArray[np.float64], positions: NDArray[np.float64], resolution: int,
                    casters: tuple[NDArray[np.float64], NDArray[np.int64]] | None = None, *,
                    frame: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None = None
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """View and orthographic projection of a sun's map, fitted to ``positions``.

    Args:
        direction: ``(3,)`` world-space direction the light travels (need not be unit).
        positions: ``(V, 3)`` world-space points to enclose: the receivers (may be empty).
        resolution: ``R``, used to pad the box by :data:`EDGE_TEXELS` texels.
        casters: optional ``(positions (V, 3), faces (F, 3))`` of the geometry that may
            shadow them; the box then reaches toward the light to the nearest caster over its
            square (the casters clipped to its four sides).  ``None``: the points are all.
        frame: :func:`directional_frame` of the same direction and points, if already known.

    Returns:
        ``(view, projection)``, each ``(4, 4) float64``.  The box is square in x, y (square
        texels); depths run from ``margin`` to ``extent_z + margin`` with
        ``margin = DEPTH_MARGIN * max extent``, so every point (and every caster part over the
        square) has NDC z strictly inside ``(-1, 1)``.
    """
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        pts = np.zeros((1, 3))
    rot, lo, hi = frame if frame is not None else directional_frame(direction, pts)
    half = 0.5 * float(max(hi[0] - lo[0], hi[1] - lo[1]))
    extent = max(2.0 * half, float(hi[2] - lo[2]))
    if not extent > 1e-12 * _scale(pts):
        extent = 1e-6 * _scale(pts)  # a single point (or nothing): any small box will do
    half = max(half, 0.5 * extent * 1e-3)  # a scene seen edge-on (a plane along the light) stays 2-D
    # Exactly EDGE_TEXELS empty texels on each side (tiny maps just double the box).
    half *= resolution / (resolution - 2.0 * EDGE_TEXELS) if resolution > 4 * EDGE_TEXELS else 2.0
    cx, cy = 0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])
    top = float(hi[2])
    if casters is not None:
        # Anything over the square, toward the light, can shadow a receiver: clip the casters
        # to the square's four sides (world-space planes of the light frame) and reach the
        # nearest part to the light (the light looks down its -z: the largest z).
        sides = np.array([rot[0], -rot[0], rot[1], -rot[1]])
        sides[:, 3] += [half - cx, half + cx, half - cy, half + cy]
        nearest = clipped_max(casters[0], casters[1], sides, rot[2])
        if nearest > top:
            top = nearest
            extent = max(extent, top - float(lo[2]))
    margin = DEPTH_MARGIN * extent
    eye_shift = np.eye(4)
    eye_shift[:3, 3] = [-cx, -cy, -(top + margin)]
    view = eye_shift @ rot
    proj = orthographic(-half, half, -half, half, 0.0, top - float(lo[2]) + 2.0 * margin)
    return view, proj


def fit_point(position: NDArray[np.float64], positions: NDArray[np.float64],
              casters: tuple[NDArray[np.float64], NDArray[np.int64]] | None = None
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """View and perspective projection of a point light's single frustum.

    Args:
        position: ``(3,)`` the light's world position.
        positions: ``(V, 3)`` world-space points to enclose: the receivers (may be empty).
        casters: optional ``(positions (V, 3), faces (F, 3))`` of the geometry that may shadow
            them: ``near`` is then also in front of every caster part inside the frustum.

    Returns:
        ``(view, projection)``, each ``(4, 4) float64``.  The frustum looks from the light at
        the centre of the points' bounds (straight down, -Y, when the light sits on it), is
        square, and its half-angle is the smallest that contains every point in front of the
        light, times 1.001, capped at ``MAX_POINT_FOV_DEG / 2``.  ``far`` is 1.01 times the
        deepest point; ``near`` half the shallowest point (or caster part inside), or
        ``1e-4 * far`` when one lies beside or behind the light (its triangles are clipped there).
    """
    lp = np.asarray(position, dtype=np.float64)
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    scale = _scale(pts - lp) if len(pts) else 1.0
    if len(pts) == 0:
        pts = (lp + np.array([0.0, -1.0, 0.0]))[None]
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    axis = centre - lp
    if not np.linalg.norm(axis) > 1e-9 * scale:
        axis = np.array([0.0, -1.0, 0.0])
    view = look_at(lp, lp + axis, (0.0, 1.0, 0.0))
    q = _apply(view, pts)[:, :3]
    depth = -q[:, 2]
    front = depth > 1e-9 * scale
    t_max = math.tan(math.radians(MAX_POINT_FOV_DEG / 2.0))
    if front.any():
        lateral = np.maximum(np.abs(q[front, 0]), np.abs(q[front, 1])) / depth[front]
        t = min(max(float(lateral.max()) * 1.001, 1e-6), t_max)
        far = 1.01 * float(depth[front].max())
    else:
        t, far = t_max, scale
    near = 0.5 * float(depth.min()) if front.all() else 1e-4 * far
    return view, _frustum(view, t, near, far, scale, casters)


def _frustum(view: NDArray[np.float64], t: float, near: float, far: float, scale: float,
             casters: tuple[NDArray[np.float64], NDArray[np.int64]] | None) -> NDArray[np.float64]:
    """The square perspective projection of half-angle ``atan(t)``; with casters, ``near`` also
    in front of the shallowest caster part inside the frustum."""
    if casters is not None:
        # The frustum's four sides (x <= -t z, ... in the light's view) and its far plane, in
        # world space: the shallowest caster part inside decides near (its nearest point has
        # the largest z, so the smallest depth is -max(z)).
        inside = np.array([-view[0] - t * view[2], view[0] - t * view[2], -view[1] - t * view[2],
                           view[1] - t * view[2], view[2] + np.array([0.0, 0.0, 0.0, far])])
        shallowest = -clipped_max(casters[0], casters[1], inside, view[2])
        if shallowest < math.inf:
            near = min(near, 0.5 * shallowest if shallowest > 1e-9 * scale else 1e-4 * far)
    near = min(max(near, 1e-6 * far), 0.5 * far)
    return perspective(math.degrees(2.0 * math.atan(t)), 1.0, near, far)


def fit_spot(position: NDArray[np.float64], direction: NDArray[np.float64], outer_angle: float,
             positions: NDArray[np.float64], casters: tuple[NDArray[np.float64], NDArray[np.int64]] | None = None
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """View and perspective projection of a spot light's frustum, along its axis.

    Args:
        position: ``(3,)`` the light's world position.
        direction: ``(3,)`` world-space direction the light travels (the cone's axis).
        outer_angle: the cone's half-angle in degrees, in ``(0, 90]``.
        positions: ``(V, 3)`` world-space points to enclose: the receivers (may be empty).
        casters: as :func:`fit_point`.

    Returns:
        ``(view, projection)``, each ``(4, 4) float64``.  The frustum looks from the light
        along ``direction``, is square, and its half-angle is the smallest that contains every
        point in front of the light, times 1.001, but at most ``outer_angle`` (the square then
        contains the cone) and ``MAX_POINT_FOV_DEG / 2``.  ``near`` and ``far`` as
        :func:`fit_point`.
    """
    lp = np.asarray(position, dtype=np.float64)
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    scale = _scale(pts - lp) if len(pts) else 1.0
    view = look_at(lp, lp + np.asarray(direction, dtype=np.float64), (0.0, 1.0, 0.0))
    q = _apply(view, pts)[:, :3]
    depth = -q[:, 2]
    front = depth > 1e-9 * scale
    t_max = math.tan(math.radians(min(outer_angle, MAX_POINT_FOV_DEG / 2.0)))
    if front.any():
        lateral = np.maximum(np.abs(q[front, 0]), np.abs(q[front, 1])) / depth[front]
        t = min(max(float(lateral.max()) * 1.001, 1e-6), t_max)
        far = 1.01 * float(depth[front].max())
    else:
        t, far = t_max, scale
    near = 0.5 * float(depth.min()) if len(pts) and front.all() else 1e-4 * far
    return view, _frustum(view, t, near, far, scale, casters)
