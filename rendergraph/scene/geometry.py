"""A scene's meshes flattened into one world-space triangle soup, the rasterizer's input."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
import numpy as np
from numpy.typing import NDArray

from rendergraph.render import transforms
from rendergraph.scene.tangents import TangentFrames, compute_tangents

__all__ = ["SceneGeometry", "flatten", "objects_key"]


@dataclass(frozen=True, eq=False)
class SceneGeometry:
    """Every object of a scene in world space, concatenated.  All arrays are read-only.

    Attributes:
        positions: ``(V, 3) float64`` world-space vertex positions.
        normals: ``(V, 3) float64`` world-space unit vertex normals (object normals times the
            inverse transpose of the model matrix, renormalized).
        uv: ``(V, 2) float64`` texture coordinates; ``(0, 0)`` where the object has none.
        has_uv: ``(V,) bool``, whether the vertex's object has texture coordinates.
        faces: ``(F, 3) int32`` indices into the vertex arrays above, counter-clockwise seen
            from the front in world space (mirrored objects have their winding reversed).
        face_object: ``(F,) int32`` index into :attr:`Scene.objects` of each face.
        face_material: ``(F,) int32`` index into :attr:`Scene.materials` of each face.
        face_has_uv: ``(F,) bool``, ``has_uv`` of the face's vertices.
        vertex_object: ``(V,) int32`` index into :attr:`Scene.objects` of each vertex.
        object_names: ``(n_objects,)`` names, so an id buffer can be labelled.

    :meth:`content_key` identifies the geometry for the process memo (BVHs, line topology).

    Computed on first use and cached (so untextured renders never pay for them):
        tangents: ``(V, 4) float64`` world-space unit tangent and handedness w (MikkTSpace
            conventions, :mod:`rendergraph.scene.tangents`).
        corner_tangents: ``(F, 3, 4) float64``, the same per face corner, split where a
            vertex's triangles disagree in handedness; what the G-buffer interpolates.
    """

    positions: NDArray[np.float64]
    normals: NDArray[np.float64]
    uv: NDArray[np.float64]
    has_uv: NDArray[np.bool_]
    faces: NDArray[np.int32]
    face_object: NDArray[np.int32]
    face_material: NDArray[np.int32]
    face_has_uv: NDArray[np.bool_]
    vertex_object: NDArray[np.int32]
    object_names: tuple[str, ...]

    @property
    def n_vertices(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    def bounds(self) -> NDArray[np.float64]:
        """``(2, 3) float64`` world-space ``[min, max]``; all zeros for an empty scene."""
        if self.n_vertices == 0:
            return np.zeros((2, 3))
        return np.stack([self.positions.min(axis=0), self.positions.max(axis=0)])

    @cached_property
    def _tangent_frames(self) -> TangentFrames:
        return compute_tangents(self.positions, self.normals, self.uv, self.faces)

    @property
    def tangents(self) -> NDArray[np.float64]:
        """``(V, 4) float64`` per-vertex tangent frames (see the class docstring)."""
        return self._tangent_frames.vertex

    @property
    def corner_tangents(self) -> NDArray[np.float64]:
        """``(F, 3, 4) float64`` per-corner tangent frames (see the class docstring)."""
        return self._tangent_frames.corner

    def content_key(self) -> str:
        """sha256 hex digest of the geometry's content, computed once.

        For a geometry :func:`flatten` built, the digest covers what it was built from: each
        object's name, object-space arrays, transform and material index, which determine every
        array here and also the object-space positions the line topology welds by.  For one
        built directly, it covers the arrays above.
        """
        return self._content_key

    @cached_property
    def _content_key(self) -> str:
        objects = self.__dict__.get("_objects")
        if objects is not None:
            return objects_key(objects)
        h = hashlib.sha256(b"rendergraph.scene.geometry/1")  # built directly from arrays
        for a in (self.positions, self.normals, self.uv, self.has_uv, self.faces, self.face_object,
                  self.face_material, self.vertex_object):
            _update(h, a)
        h.update(repr(self.object_names).encode())
        return h.hexdigest()

    def triangles(self) -> NDArray[np.float64]:
        """``(F, 3, 3) float64`` world-space corner positions per face."""
        return self.positions[self.faces]


def objects_key(objects: Sequence) -> str:
    """The :meth:`SceneGeometry.content_key` of ``flatten(objects)``, without flattening: each
    object's name, material index, object-space arrays and transform."""
    h = hashlib.sha256(b"rendergraph.scene.geometry/1")
    for o in objects:
        h.update(f"{o.name!r} {o.material_index}".encode())
        for a in (o.positions, o.faces, o.normals, o.uv, o.transform):
            _update(h, a)
    return h.hexdigest()


_IDENTITY = np.eye(4)


def column_bounds(a: NDArray) -> tuple[NDArray, NDArray]:
    """``(a.min(axis=0), a.max(axis=0))`` of an ``(N, C)`` array, column by column: the same
    numbers, 20x faster for a few columns (numpy reduces an ``(N, 3)`` array along axis 0 in
    tiny inner loops; a strided column is one loop)."""
    lo = np.array([a[:, k].min() for k in range(a.shape[1])], dtype=a.dtype)
    hi = np.array([a[:, k].max() for k in range(a.shape[1])], dtype=a.dtype)
    return lo, hi


def world_bounds(objects: Sequence) -> NDArray[np.float64]:
    """``flatten(objects).bounds()`` without flattening: the world-space positions only (no
    normals, no concatenation), the same numbers."""
    if not objects or all(len(o.positions) == 0 for o in objects):
        return np.zeros((2, 3))
    lo, hi = [], []
    for obj in objects:
        if not len(obj.positions):
            continue
        if np.array_equal(obj.transform, _IDENTITY):
            # transform_points by the identity gives each coordinate plus 0.0 exactly (only a
            # -0.0 changes, to +0.0), so the bounds are the positions' own, plus 0.0.
            p_lo, p_hi = column_bounds(obj.positions)
            lo.append(p_lo + 0.0)
            hi.append(p_hi + 0.0)
        else:
            p_lo, p_hi = column_bounds(transforms.transform_points(obj.transform, obj.positions)[:, :3])
            lo.append(p_lo)
            hi.append(p_hi)
    return np.stack([np.min(lo, axis=0), np.max(hi, axis=0)])


def flatten(objects: Sequence) -> SceneGeometry:
    """Concatenate :class:`~rendergraph.scene.model.MeshObject` s into a :class:`SceneGeometry`."""
    pos, nrm, uv, has_uv, faces, f_obj, f_mat, v_obj = [], [], [], [], [], [], [], []
    offset = 0
    for i, obj in enumerate(objects):
        m = obj.transform
        n_v = len(obj.positions)
        pos.append(transforms.transform_points(m, obj.positions)[:, :3])
        nrm.append(transforms.transform_normals(m, obj.normals))
        uv.append(obj.uv if obj.uv is not None else np.zeros((n_v, 2)))
        has_uv.append(np.full(n_v, obj.uv is not None))
        f = obj.faces.astype(np.int64)
        if np.linalg.det(m[:3, :3]) < 0:
            f = f[:, [0, 2, 1]]  # a mirror turns counter-clockwise into clockwise
        faces.append(f + offset)
        f_obj.append(np.full(len(f), i, dtype=np.int32))
        f_mat.append(np.full(len(f), obj.material_index, dtype=np.int32))
        v_obj.append(np.full(n_v, i, dtype=np.int32))
        offset += n_v

    def cat(parts: list, shape: tuple[int, ...], dtype: type) -> NDArray:
        a = np.concatenate(parts).astype(dtype, copy=False) if parts else np.zeros(shape, dtype=dtype)
        a = np.ascontiguousarray(a)
        a.flags.writeable = False
        return a

    all_faces = cat(faces, (0, 3), np.int32)
    all_has_uv = cat(has_uv, (0,), np.bool_)
    face_has_uv = all_has_uv[all_faces[:, 0]] if len(all_faces) else np.zeros(0, dtype=bool)
    face_has_uv = np.ascontiguousarray(face_has_uv)
    face_has_uv.flags.writeable = False
    geometry = SceneGeometry(
        positions=cat(pos, (0, 3), np.float64),
        normals=cat(nrm, (0, 3), np.float64),
        uv=cat(uv, (0, 2), np.float64),
        has_uv=all_has_uv,
        faces=all_faces,
        face_object=cat(f_obj, (0,), np.int32),
        face_material=cat(f_mat, (0,), np.int32),
        face_has_uv=face_has_uv,
        vertex_object=cat(v_obj, (0,), np.int32),
        object_names=tuple(o.name for o in objects),
    )
    # The (immutable) objects, for content_key(): hashing them is what identifies the geometry.
    geometry.__dict__["_objects"] = tuple(objects)
    return geometry


def _update(h: hashlib._Hash, a: NDArray | None) -> None:
    """Feed an array (its dtype, shape and bytes) or ``None`` into a digest."""
    if a is None:
        h.update(b"none;")
        return
    h.update(f"{a.dtype.str}{a.shape};".encode())
    h.update(np.ascontiguousarray(a))  # the buffer itself: no copy of a contiguous array
