"""Mesh checks and repairs: what makes loaded triangle data safe to rasterize.

Two kinds of problem, treated differently:

* **Errors** -- data nothing sensible can be made of: no triangles, NaN or Inf positions,
  face indices outside the vertex array, arrays of the wrong shape.  These raise
  :class:`~rendergraph.errors.SceneError` naming the file and the mesh.
* **Repairs** -- data that is common in real files and has an obvious fix: zero-area
  triangles (dropped), zero-length or non-finite normals (replaced by smooth ones), normals
  that face against their triangles (replaced), triangles facing against all three of their
  vertex normals (turned round: slivers folded over at a pole), a file whose normals mostly
  disagree with its winding (winding reversed), non-finite texture coordinates (zeroed).
  All repairs of one mesh are reported together in **one** :class:`MeshRepairWarning`,
  never one per face.

Missing normals are not a problem: :func:`smooth_vertex_normals` computes them, silently.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rendergraph.errors import SceneError
from rendergraph.scene.limits import MIN_LENGTH, coordinate_problem
from rendergraph.warn import RenderGraphWarning

__all__ = [
    "SceneWarning",
    "MeshRepairWarning",
    "PreparedMesh",
    "prepare_mesh",
    "warn_repairs",
    "face_normals",
    "smooth_vertex_normals",
]

#: A triangle is degenerate when ``|cross| <= DEGENERATE_RTOL * diagonal**2`` (twice its area,
#: relative to the squared bounding-box diagonal).  A 1M-triangle mesh's faces are ~1e-6.
DEGENERATE_RTOL = 1e-12
#: A normal shorter than this is "zero-length" (file normals are usually unit or near it).
ZERO_NORMAL = 1e-8


class SceneWarning(RenderGraphWarning):
    """Base of the warnings rendergraph issues while loading scenes."""


class MeshRepairWarning(SceneWarning):
    """A mesh was repaired on load; the one message per mesh lists every repair and its count."""


@dataclass(frozen=True)
class PreparedMesh:
    """Checked and repaired mesh arrays, ready for :class:`~rendergraph.scene.model.MeshObject`.

    Attributes:
        positions: ``(V, 3) float64``, finite, object space.
        faces: ``(F, 3) int32``, counter-clockwise seen from the front, every index in
            ``[0, V)``, no zero-area triangle; ``F >= 1``.
        normals: ``(V, 3) float64``, unit length.
        uv: ``(V, 2) float64`` finite, or ``None``.
        repairs: human-readable repairs done (empty when the data was clean).
    """

    positions: NDArray[np.float64]
    faces: NDArray[np.int32]
    normals: NDArray[np.float64]
    uv: NDArray[np.float64] | None
    repairs: tuple[str, ...] = ()


def _fail(message: str, *, file: str | None, name: str, hint: str | None = None) -> SceneError:
    return SceneError(f"mesh '{name}': {message}", file=file, hint=hint, object=name)


def face_normals(positions: NDArray[np.float64], faces: NDArray[np.integer]) -> NDArray[np.float64]:
    """Unnormalized face normals ``(F, 3) float64``: the cross product of two edges.

    Its length is twice the triangle's area, so summing these onto vertices weights each face
    by its area.  Counter-clockwise corners give a normal towards the viewer.
    """
    p0 = positions[faces[:, 0]]
    return np.cross(positions[faces[:, 1]] - p0, positions[faces[:, 2]] - p0)


def _accumulate(faces: NDArray[np.integer], fn: NDArray[np.float64], n_vertices: int) -> NDArray[np.float64]:
    """Sum each face's ``fn`` onto its three corners: ``(n_vertices, 3)``."""
    index = faces.reshape(-1)
    weights = np.repeat(fn, 3, axis=0)  # row k of index is corner k % 3 of face k // 3
    return np.stack([np.bincount(index, weights[:, c], minlength=n_vertices) for c in range(3)], axis=1)


def _normalize(v: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = (length[:, 0] > 0) & np.isfinite(length[:, 0])
    out = np.zeros_like(v)
    np.divide(v, length, out=out, where=ok[:, None])
    return out, ok


def smooth_vertex_normals(positions: ArrayLike, faces: ArrayLike) -> NDArray[np.float64]:
    """Area-weighted vertex normals ``(V, 3) float64``, unit wherever a vertex is used.

    Vertices at the same position are treated as one (files split a vertex wherever its uv or
    normal changes; the surface is still smooth there).  Where the welded sum cancels out (two
    sheets back to back), the vertex's own faces are used; failing that, its first face's
    normal.  Vertices used by no face get ``(0, 0, 0)``.

    Args:
        positions: ``(V, 3)`` float.
        faces: ``(F, 3)`` int, no zero-area triangle needed but tolerated.
    """
    pos = np.asarray(positions, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = face_normals(pos, f)
    _, weld = np.unique(pos, axis=0, return_inverse=True)
    weld = weld.reshape(-1)
    welded = _accumulate(weld[f], fn, int(weld.max()) + 1 if len(weld) else 0)[weld]
    normals, ok = _normalize(welded)
    if not ok.all():
        own, own_ok = _normalize(_accumulate(f, fn, len(pos)))
        fix = ~ok & own_ok
        normals[fix] = own[fix]
        ok |= fix
    if not ok.all():
        unit_fn, fn_ok = _normalize(fn)
        for corner in range(3):
            need = ~ok[f[:, corner]] & fn_ok
            normals[f[need, corner]] = unit_fn[need]
            ok[f[need, corner]] = True
    return normals


def _check_shapes(positions: ArrayLike, faces: ArrayLike, *, file: str | None,
                  name: str) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    pos = np.asarray(positions)
    f = np.asarray(faces)
    if pos.ndim != 2 or pos.shape[1] != 3 or not np.issubdtype(pos.dtype, np.number):
        raise _fail(f"positions must be a (V, 3) array of numbers, got shape {pos.shape} {pos.dtype}",
                    file=file, name=name)
    if f.size == 0 or pos.shape[0] == 0:
        raise _fail(f"is empty ({pos.shape[0]} vertices, {f.shape[0] if f.ndim else 0} triangles)",
                    file=file, name=name, hint="check that the file holds a triangle mesh, not just points or lines")
    if f.ndim != 2 or f.shape[1] != 3:
        raise _fail(f"faces must be a (F, 3) array of vertex indices, got shape {f.shape}", file=file, name=name,
                    hint="triangulate polygons before building the mesh")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.issubdtype(f.dtype, np.floating) or not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
            raise _fail(f"face indices must be integers, got {f.dtype}", file=file, name=name)
    return np.array(pos, dtype=np.float64), f.astype(np.int64, copy=False)  # copy: outputs become read-only


def prepare_mesh(
    positions: ArrayLike,
    faces: ArrayLike,
    normals: ArrayLike | None = None,
    uv: ArrayLike | None = None,
    *,
    name: str,
    file: str | None = None,
    warn: bool = True,
) -> PreparedMesh:
    """Check mesh arrays and repair what can be repaired (see the module docstring).

    Args:
        positions: ``(V, 3)`` object-space positions.
        faces: ``(F, 3)`` vertex indices, counter-clockwise seen from outside.
        normals: ``(V, 3)`` per-vertex normals from the file, or ``None`` to compute smooth
            area-weighted ones.
        uv: ``(V, 2)`` texture coordinates, or ``None``.
        name: the mesh's name, for messages.
        file: the file it came from, for messages.
        warn: issue the one :class:`MeshRepairWarning` when something was repaired.

    Returns:
        The repaired arrays; unused vertices are removed and indices renumbered.

    Raises:
        SceneError: empty mesh, NaN/Inf positions, out-of-range indices, bad shapes, or every
            triangle of zero area.
    """
    pos, f = _check_shapes(positions, faces, file=file, name=name)
    n_vertices = pos.shape[0]
    bad_pos = ~np.isfinite(pos).all(axis=1)
    if bad_pos.any():
        first = int(np.argmax(bad_pos))
        raise _fail(f"{int(bad_pos.sum())} of {n_vertices} vertices have NaN or Inf coordinates "
                    f"(first: vertex {first} = {pos[first].tolist()})", file=file, name=name,
                    hint="fix or remove those vertices in the file")
    # Before any arithmetic: a coordinate near 1e300 overflows the area test below and would be
    # reported as "zero area" after numpy's overflow warnings.
    far_out = coordinate_problem(pos)
    if far_out:
        raise _fail(f"vertices: {far_out}", file=file, name=name,
                    hint="the file's units are off, or the data is damaged; scale the model down in the file")
    span = pos.max(axis=0) - pos.min(axis=0)
    largest = float(span.max())
    extent = largest * float(np.linalg.norm(span / largest)) if largest > 0 else 0.0  # no underflow at 1e-200
    if 0.0 < extent < MIN_LENGTH:
        raise _fail(f"is only {extent:.3g} across, smaller than {MIN_LENGTH:.0e}, the smallest length the renderer "
                    "handles", file=file, name=name, hint="scale the model up in the file")
    out_of_range = (f < 0) | (f >= n_vertices)
    if out_of_range.any():
        bad_face = int(np.argmax(out_of_range.any(axis=1)))
        raise _fail(f"{int(out_of_range.any(axis=1).sum())} triangles use vertex indices outside [0, {n_vertices}) "
                    f"(first: triangle {bad_face} = {f[bad_face].tolist()})", file=file, name=name,
                    hint="the file's faces refer to vertices it does not have; re-export it")

    nrm = None
    if normals is not None:
        nrm = np.asarray(normals, dtype=np.float64)
        if nrm.shape != pos.shape:
            raise _fail(f"normals must have shape {pos.shape}, got {nrm.shape}", file=file, name=name)
    tex = None
    if uv is not None:
        tex = np.array(uv, dtype=np.float64)
        if tex.shape != (n_vertices, 2):
            raise _fail(f"uv must have shape ({n_vertices}, 2), got {tex.shape}", file=file, name=name)

    repairs: list[str] = []
    # Degenerate triangles: repeated corners, or (near-)collinear ones.  Dropped, never rendered.
    diag2 = float(np.sum((pos.max(axis=0) - pos.min(axis=0)) ** 2))
    fn = face_normals(pos, f)
    twice_area = np.linalg.norm(fn, axis=1)
    degenerate = twice_area <= DEGENERATE_RTOL * diag2
    if degenerate.all():
        raise _fail(f"all {len(f)} triangles have zero area", file=file, name=name,
                    hint="the mesh is flat or collapsed; check its scale and export settings")
    if degenerate.any():
        repairs.append(f"dropped {int(degenerate.sum())} zero-area triangles")
        f, fn = f[~degenerate], fn[~degenerate]

    # Vertices no remaining triangle uses carry nothing to render; renumber without them.
    used = np.zeros(n_vertices, dtype=bool)
    used[f.reshape(-1)] = True
    if not used.all():
        remap = np.cumsum(used) - 1
        f = remap[f]
        pos = pos[used]
        nrm = None if nrm is None else nrm[used]
        tex = None if tex is None else tex[used]

    if tex is not None:
        bad_uv = ~np.isfinite(tex).all(axis=1)
        if bad_uv.any():
            tex[bad_uv] = 0.0
            repairs.append(f"zeroed {int(bad_uv.sum())} non-finite texture coordinates")

    smooth = smooth_vertex_normals(pos, f)
    if nrm is None:
        out_normals = smooth
    else:
        out_normals, f = _repair_normals(nrm, smooth, pos, f, fn, repairs)

    if repairs and warn:
        warn_repairs(file, [f"mesh '{name}': " + "; ".join(repairs)], stacklevel=3)
    arrays = [np.ascontiguousarray(pos), f.astype(np.int32), np.ascontiguousarray(out_normals)]
    if tex is not None:
        arrays.append(np.ascontiguousarray(tex))
    for a in arrays:
        a.flags.writeable = False  # lets MeshObject take them without another copy
    return PreparedMesh(arrays[0], arrays[1], arrays[2], arrays[3] if tex is not None else None, tuple(repairs))


def warn_repairs(file: str | None, repairs: list[str], *, stacklevel: int = 2) -> None:
    """Issue the one :class:`MeshRepairWarning` of a file: everything repaired in it, mesh by mesh.

    ``repairs`` holds one entry per mesh (``"mesh 'lid': dropped 2 zero-area triangles"``) or
    per repair to the file itself; nothing is issued when it is empty.
    """
    if repairs:
        where = f"{file}: " if file else ""
        warnings.warn(MeshRepairWarning(where + "; ".join(repairs)), stacklevel=stacklevel + 1)


def _repair_normals(nrm: NDArray[np.float64], smooth: NDArray[np.float64], pos: NDArray[np.float64],
                    f: NDArray[np.int64], fn: NDArray[np.float64],
                    repairs: list[str]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """File normals made unit and consistent with the winding; may reverse the winding."""
    length = np.linalg.norm(nrm, axis=1)
    bad = ~np.isfinite(length) | (length < ZERO_NORMAL)
    unit = np.where(bad[:, None], 0.0, nrm / np.where(bad, 1.0, length)[:, None])
    # Each vertex's own faces (not welded: a split vertex belongs to one side of a crease).
    own = _accumulate(f, fn, len(pos))
    agree = np.einsum("ij,ij->i", unit, own)
    weight = np.linalg.norm(own, axis=1)
    opposite = (agree < 0) & ~bad
    if weight[opposite].sum() > 0.5 * weight[~bad].sum():
        # Most normals disagree with the winding: the winding is the odd one out.
        f = f[:, [0, 2, 1]]
        fn, smooth = -fn, -smooth
        opposite = (agree > 0) & ~bad
        repairs.append("reversed the winding of every triangle to match the file's normals")
    if bad.any():
        repairs.append(f"replaced {int(bad.sum())} zero-length or non-finite normals")
    if opposite.any():
        repairs.append(f"replaced {int(opposite.sum())} normals facing against their triangles")
    replace = bad | opposite
    unit[replace] = smooth[replace]
    # A triangle facing against all three of its (now consistent) vertex normals is folded over
    # the surface around it -- teapot.obj's knob pole has such slivers.  Turn it round so
    # culling and outlines treat it like its neighbours.
    folded = (np.einsum("fj,fcj->fc", fn, unit[f]) < 0).all(axis=1)
    if folded.any():
        f = f.copy()
        f[folded] = f[folded][:, [0, 2, 1]]
        repairs.append(f"turned round {int(folded.sum())} triangles facing against all their vertex normals")
    return unit, f
