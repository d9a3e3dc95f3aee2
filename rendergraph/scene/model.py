"""What a scene is: camera, lights, Phong materials and triangle meshes, as frozen dataclasses.

Spaces follow :mod:`rendergraph.render.transforms`: world space is right-handed and +Y up; a mesh's
positions are in its own *object* space and its ``transform`` maps them to world space.
Colours are linear RGB.  Every array is ``float64`` (``int32`` for indices) and read-only; a
dataclass never changes after construction -- derive a new one with ``with_*`` or
:func:`dataclasses.replace`.  Equality is identity: compare scenes with
:meth:`Scene.content_key`.

Construct meshes from raw arrays with :meth:`MeshObject.from_arrays`, which checks and
repairs them (:mod:`rendergraph.scene.validate`); the plain constructor only checks shapes
and insists on finite, unit normals.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rendergraph.errors import SceneError
from rendergraph.render import transforms
from rendergraph.scene.geometry import SceneGeometry, column_bounds, flatten, objects_key
from rendergraph.scene.limits import MAX_CAMERA_COORDINATE, MAX_RADIANCE, MIN_LENGTH, coordinate_problem, flattening_problem
from rendergraph.scene.parts import SceneView
from rendergraph.scene.parts import part_key as scene_part_key
from rendergraph.scene.textures import MaterialTextures, Texture, material_textures
from rendergraph.scene.validate import prepare_mesh

__all__ = ["Camera", "Light", "Material", "MeshObject", "Scene", "LightKind", "FALLOFF_MODELS", "file_sha256"]

LightKind = Literal["ambient", "directional", "point", "spot"]

#: Named point-light falloffs as ``(constant, linear, quadratic)`` attenuation coefficients.
FALLOFF_MODELS: dict[str, tuple[float, float, float]] = {
    "none": (1.0, 0.0, 0.0),
    "linear": (0.0, 1.0, 0.0),
    "inverse_square": (0.0, 0.0, 1.0),
}


def _vec(value: ArrayLike, n: int, what: str) -> NDArray[np.float64]:
    """A read-only finite float64 vector of length ``n`` (a scalar is broadcast)."""
    try:
        a = np.array(np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)))
    except (TypeError, ValueError, OverflowError):
        raise SceneError(f"{what} must be {n} numbers, got {value!r}") from None
    if not np.isfinite(a).all():
        raise SceneError(f"{what} must be finite, got {a.tolist()}")
    a.flags.writeable = False
    return a


def _number(value: Any, what: str) -> float:
    """``float(value)``, or a :class:`SceneError` naming ``what`` when it is not a number."""
    if isinstance(value, bool):
        raise SceneError(f"{what} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise SceneError(f"{what} must be a number, got {value!r}") from None


def _frozen(a: NDArray[Any]) -> NDArray[Any]:
    """``a`` read-only; a writeable array is copied first so the caller's array stays theirs."""
    if a.flags.writeable or not a.flags.c_contiguous:
        a = np.array(a, order="C")
        a.flags.writeable = False
    return a


def _set(obj: object, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


def _colour(value: ArrayLike, what: str) -> NDArray[np.float64]:
    c = _vec(value, 3, what)
    if (c < 0).any():
        raise SceneError(f"{what} must be non-negative, got {c.tolist()}")
    return c


@dataclass(frozen=True, eq=False)
class Camera:
    """A perspective pinhole camera.

    Attributes:
        position: ``(3,) float64`` world-space eye point.
        target: ``(3,) float64`` world-space point looked at (not equal to ``position``).
        up: ``(3,) float64`` approximate world up; need not be unit or orthogonal.
        fov_y_deg: vertical field of view in degrees, in ``(0, 180)``.
        near, far: view-depth clip distances, ``0 < near < far < inf``.
        width, height: image resolution in pixels, ``>= 1``.
        window: ``(x0, y0, w, h)``, the pixels of the ``width x height`` image to render
            (a screen tile), or ``None`` for all of them.  Pose and projection are the whole
            image's: a windowed render is, pixel for pixel, the crop of the whole one, and
            whatever is fitted to the view (a shadow map) is fitted to the whole view.
    """

    position: NDArray[np.float64]
    target: NDArray[np.float64]
    up: NDArray[np.float64] = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    fov_y_deg: float = 45.0
    near: float = 0.1
    far: float = 100.0
    width: int = 512
    height: int = 512
    window: tuple[int, int, int, int] | None = None

    def __post_init__(self) -> None:
        for name in ("position", "target", "up"):
            _set(self, name, _vec(getattr(self, name), 3, f"camera {name}"))
        for name in ("position", "target", "up"):
            if np.abs(getattr(self, name)).max() > MAX_CAMERA_COORDINATE:
                raise SceneError(f"camera {name} {getattr(self, name).tolist()} is beyond "
                                 f"+-{MAX_CAMERA_COORDINATE:.0e}, the farthest the renderer handles exactly",
                                 hint="keep the scene near the origin")
        if np.linalg.norm(self.target - self.position) == 0:
            raise SceneError("camera position and target are the same point", hint="move the target")
        if np.linalg.norm(self.up) == 0:
            raise SceneError("camera up is the zero vector", hint="use [0, 1, 0]")
        forward = self.target - self.position
        f, u = forward / np.abs(forward).max(), self.up / np.abs(self.up).max()  # scaled: no overflow
        if np.linalg.norm(np.cross(f, u)) <= 1e-9 * np.linalg.norm(f) * np.linalg.norm(u):
            raise SceneError(f"camera up {self.up.tolist()} is parallel to the view direction {forward.tolist()}: the "
                             "image's rotation is undefined", hint="give an up that is not along the line of sight")
        try:
            fov, near, far = float(self.fov_y_deg), float(self.near), float(self.far)
        except (TypeError, ValueError):
            raise SceneError(f"camera fov_y, near and far must be numbers, got {self.fov_y_deg!r}, {self.near!r}, "
                             f"{self.far!r}", hint="e.g. fov_y 45, near 0.1, far 100") from None
        if not 0.0 < fov < 180.0:
            raise SceneError(f"camera fov_y must be in (0, 180) degrees, got {fov:g}", hint="try 45")
        if not (0.0 < near < far and math.isfinite(far)):
            raise SceneError(f"camera needs 0 < near < far < inf, got near={near:g}, far={far:g}",
                             hint="e.g. near 0.1, far 100")
        if near < MIN_LENGTH:
            raise SceneError(f"camera near {near:g} is below {MIN_LENGTH:.0e}, the smallest depth the float32 G-buffer "
                             "holds exactly", hint="move near out (e.g. 0.1); a scene that small needs scaling up")
        if far > MAX_CAMERA_COORDINATE:
            raise SceneError(f"camera far {far:g} is beyond {MAX_CAMERA_COORDINATE:.0e}, the farthest the renderer "
                             "handles exactly", hint="bring far in to just past the scene")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise SceneError(f"camera {name} must be a positive integer, got {v!r}")
        _set(self, "fov_y_deg", fov)
        _set(self, "near", near)
        _set(self, "far", far)
        _set(self, "width", int(self.width))
        _set(self, "height", int(self.height))
        if self.window is not None:
            try:
                x0, y0, w, h = (int(v) for v in self.window)
            except (TypeError, ValueError):
                raise SceneError(f"camera window must be (x0, y0, width, height), got {self.window!r}") from None
            if not (x0 >= 0 and y0 >= 0 and w >= 1 and h >= 1 and x0 + w <= self.width and y0 + h <= self.height):
                raise SceneError(f"camera window {(x0, y0, w, h)} is not inside the {self.width}x{self.height} image",
                                 hint="x0 + width <= the camera's width, y0 + height <= its height, sizes >= 1")
            _set(self, "window", (x0, y0, w, h))

    @property
    def aspect(self) -> float:
        """``width / height``."""
        return self.width / self.height

    @property
    def forward(self) -> NDArray[np.float64]:
        """``(3,)`` unit world-space viewing direction (towards the target)."""
        d = self.target - self.position
        return d / np.linalg.norm(d)

    def view_matrix(self) -> NDArray[np.float64]:
        """``(4, 4)`` world-to-view matrix (:func:`rendergraph.render.transforms.look_at`)."""
        return transforms.look_at(self.position, self.target, self.up)

    def projection_matrix(self) -> NDArray[np.float64]:
        """``(4, 4)`` view-to-clip OpenGL perspective with this camera's aspect."""
        return transforms.perspective(self.fov_y_deg, self.aspect, self.near, self.far)

    def world_to_clip(self) -> NDArray[np.float64]:
        """``projection_matrix() @ view_matrix()``."""
        return self.projection_matrix() @ self.view_matrix()

    @property
    def frame(self) -> tuple[int, int, int, int]:
        """``(x0, y0, w, h)``: the pixels rendered, the whole image unless a window is set."""
        return self.window if self.window is not None else (0, 0, self.width, self.height)

    def with_resolution(self, width: int, height: int) -> Camera:
        """The same camera rendering ``width x height`` pixels (the vertical fov is kept; a
        window is dropped, since it counted the old pixels)."""
        return dataclasses.replace(self, width=width, height=height, window=None)

    def with_window(self, window: tuple[int, int, int, int] | None) -> Camera:
        """The same camera rendering only the pixels ``window = (x0, y0, w, h)`` of its image."""
        return dataclasses.replace(self, window=window)

    def describe(self) -> dict[str, Any]:
        """Canonical JSON-able description (used by :meth:`Scene.content_key`)."""
        return {"position": self.position.tolist(), "target": self.target.tolist(), "up": self.up.tolist(),
                "fov_y": self.fov_y_deg, "near": self.near, "far": self.far,
                "resolution": [self.width, self.height],
                **({} if self.window is None else {"window": list(self.window)})}


@dataclass(frozen=True, eq=False)
class Light:
    """One light of the Phong model.

    Attributes:
        kind: ``"ambient"`` (uniform, no position or direction), ``"directional"`` (a sun),
            ``"point"`` or ``"spot"`` (a point light limited to a cone).
        color: ``(3,) float64`` linear RGB, non-negative; the light's radiance is
            ``color * intensity``.
        intensity: scalar multiplier, ``>= 0``.
        direction: ``(3,) float64`` unit world-space direction **the light travels**, from the
            light towards the scene (a sun overhead has ``(0, -1, 0)``); the vector towards the
            light, ``L`` in the Phong model, is ``-direction``.  Directional lights and spot
            lights (the axis of the cone), ``None`` otherwise.
        position: ``(3,) float64`` world-space position of a point or spot light, ``None``
            otherwise.
        falloff: point- and spot-light attenuation coefficients ``(constant, linear,
            quadratic)``; the light reaching distance ``d`` is scaled by
            ``1 / (c + l*d + q*d**2)`` (:meth:`attenuation`).  ``(1, 0, 0)`` is no falloff,
            ``(0, 0, 1)`` physical inverse-square.  Non-negative, not all zero.  Ignored for
            other kinds.
        casts_shadows: whether shadow passes render a map for it (never for ambient lights).
        name: for messages and per-light outputs; may be empty.
        inner_angle, outer_angle: a spot light's cone, in degrees from its axis, ``0 <=
            inner <= outer <= 90`` and ``outer > 0``: full light within ``inner``, none beyond
            ``outer``, a smoothstep in the cosine of the angle between
            (:mod:`rendergraph.render.lighting`).  ``None`` at construction means 0 and 45
            (glTF's defaults); ``None`` for other kinds.
    """

    kind: LightKind
    color: NDArray[np.float64] = field(default_factory=lambda: np.ones(3))
    intensity: float = 1.0
    direction: NDArray[np.float64] | None = None
    position: NDArray[np.float64] | None = None
    falloff: tuple[float, float, float] = (0.0, 0.0, 1.0)
    casts_shadows: bool = False
    name: str = ""
    inner_angle: float | None = None
    outer_angle: float | None = None

    def __post_init__(self) -> None:
        label = f"light '{self.name}'" if self.name else f"{self.kind} light"
        if self.kind not in ("ambient", "directional", "point", "spot"):
            raise SceneError(f"{label}: kind must be 'ambient', 'directional', 'point' or 'spot', got {self.kind!r}")
        _set(self, "color", _colour(self.color, f"{label} color"))
        intensity = float(self.intensity)
        if not (math.isfinite(intensity) and intensity >= 0):
            raise SceneError(f"{label}: intensity must be a finite number >= 0, got {self.intensity!r}")
        _set(self, "intensity", intensity)
        peak = float(np.max(self.color)) * intensity
        if not peak <= MAX_RADIANCE:
            raise SceneError(f"{label}: radiance (color x intensity) reaches {peak:.3g}, beyond {MAX_RADIANCE:g}, "
                             "where shaded colours would overflow float32 buffers",
                             hint="lower the intensity (scene units are relative: 1 is a bright sun)")
        if self.kind in ("directional", "spot"):
            if self.direction is None:
                raise SceneError(f"{label}: a {self.kind} light needs a direction", hint="e.g. [-1, -2, -1]")
            d = _vec(self.direction, 3, f"{label} direction")
            # Scale by the largest component first: np.linalg.norm squares, so a direction
            # of 1e154 would overflow to inf (and 1e-160 underflow to 0) although it is fine.
            big = float(np.max(np.abs(d)))
            if big == 0:
                raise SceneError(f"{label}: direction is the zero vector", hint="give the way the light travels")
            d = d / big
            d = d / float(np.linalg.norm(d))
            d.flags.writeable = False
            _set(self, "direction", d)
        elif self.direction is not None:
            raise SceneError(f"{label}: only directional and spot lights have a direction")
        if self.kind in ("point", "spot"):
            if self.position is None:
                raise SceneError(f"{label}: a {self.kind} light needs a position")
            _set(self, "position", _vec(self.position, 3, f"{label} position"))
        elif self.position is not None:
            raise SceneError(f"{label}: only point and spot lights have a position")
        if self.kind == "spot":
            inner = 0.0 if self.inner_angle is None else float(self.inner_angle)
            outer = 45.0 if self.outer_angle is None else float(self.outer_angle)
            if not (math.isfinite(inner) and math.isfinite(outer) and 0.0 <= inner <= outer <= 90.0 and outer > 0.0):
                raise SceneError(f"{label}: cone angles must satisfy 0 <= inner_angle <= outer_angle <= 90 degrees "
                                 f"with outer_angle > 0, got inner {self.inner_angle!r}, outer {self.outer_angle!r}",
                                 hint="e.g. inner_angle 20, outer_angle 30 (degrees from the spot's axis)")
            _set(self, "inner_angle", inner)
            _set(self, "outer_angle", outer)
        elif self.inner_angle is not None or self.outer_angle is not None:
            raise SceneError(f"{label}: only spot lights have cone angles")
        falloff = tuple(float(x) for x in _vec(self.falloff, 3, f"{label} falloff"))
        if min(falloff) < 0 or max(falloff) == 0:
            raise SceneError(f"{label}: falloff (constant, linear, quadratic) must be >= 0 and not all zero, "
                             f"got {list(falloff)}")
        _set(self, "falloff", falloff)
        if self.kind == "ambient" and self.casts_shadows:
            raise SceneError(f"{label}: ambient light cannot cast shadows", hint="set casts_shadows to false")
        _set(self, "casts_shadows", bool(self.casts_shadows))
        _set(self, "name", str(self.name))

    @property
    def radiance(self) -> NDArray[np.float64]:
        """``(3,) float64``: ``color * intensity``."""
        return self.color * self.intensity

    def attenuation(self, distance: ArrayLike) -> NDArray[np.float64]:
        """``1 / (c + l*d + q*d**2)`` for a point or spot light (1 for other kinds); same shape
        as ``distance``.  A spot light's cone is not part of it.

        Inverse-square is infinite at ``d = 0``; shading code should clamp ``d`` to a small
        positive minimum.
        """
        d = np.asarray(distance, dtype=np.float64)
        if self.kind not in ("point", "spot"):
            return np.ones_like(d)
        c, lin, q = self.falloff
        with np.errstate(divide="ignore"):
            return 1.0 / (c + lin * d + q * d * d)

    def describe(self) -> dict[str, Any]:
        d: dict[str, Any] = {"type": self.kind, "name": self.name, "color": self.color.tolist(),
                             "intensity": self.intensity, "casts_shadows": self.casts_shadows}
        if self.direction is not None:
            d["direction"] = self.direction.tolist()
        if self.position is not None:
            d["position"] = self.position.tolist()
            d["falloff"] = list(self.falloff)
        if self.kind == "spot":
            d["inner_angle"], d["outer_angle"] = self.inner_angle, self.outer_angle
        return d


@dataclass(frozen=True, eq=False)
class Material:
    """A Phong material.

    Attributes:
        name: unique within a scene.
        ambient: ``(3,) float64`` ambient reflectance; ``None`` at construction means "same as
            diffuse".
        diffuse: ``(3,) float64`` diffuse reflectance (albedo); multiplied by the diffuse
            texture where there is one.
        specular: ``(3,) float64`` specular reflectance.
        shininess: Phong exponent, ``> 0`` (about 1 = rough, 100+ = glossy).
        diffuse_texture: base-colour image (sRGB-encoded) that multiplies ``diffuse`` and
            ``ambient``: a file (decoded when rendered, wrap ``repeat``), a decoded
            :class:`rendergraph.scene.textures.Texture` (glTF images, with their sampler's wrap), or
            ``None``.
        normal_texture: tangent-space normal map (linear; file or ``Texture``), or ``None``.
        normal_scale: multiplies the normal map's x and y (glTF ``normalTexture.scale``,
            MTL ``-bm``); 0 leaves the surface flat.

    A colour may be given as a scalar factor (grey): ``diffuse=0.8`` is ``(0.8, 0.8, 0.8)``.
    See ``docs/materials.md``.
    """

    name: str
    ambient: NDArray[np.float64] | None = None
    diffuse: NDArray[np.float64] = field(default_factory=lambda: np.full(3, 0.8))
    specular: NDArray[np.float64] = field(default_factory=lambda: np.full(3, 0.2))
    shininess: float = 32.0
    diffuse_texture: Path | Texture | None = None
    normal_texture: Path | Texture | None = None
    normal_scale: float = 1.0

    def __post_init__(self) -> None:
        label = f"material '{self.name}'"
        _set(self, "diffuse", _colour(self.diffuse, f"{label} diffuse"))
        _set(self, "ambient", self.diffuse if self.ambient is None else _colour(self.ambient, f"{label} ambient"))
        _set(self, "specular", _colour(self.specular, f"{label} specular"))
        shininess = _number(self.shininess, f"{label}: shininess")
        if not (math.isfinite(shininess) and shininess > 0):
            raise SceneError(f"{label}: shininess must be a finite number > 0, got {self.shininess!r}",
                             hint="try 32")
        _set(self, "shininess", shininess)
        for name in ("diffuse_texture", "normal_texture"):
            v = getattr(self, name)
            if v is not None and not isinstance(v, Texture):  # a decoded Texture stays as it is
                _set(self, name, Path(v))
        scale = _number(self.normal_scale, f"{label}: normal_scale")
        if not math.isfinite(scale):
            raise SceneError(f"{label}: normal_scale must be a finite number, got {self.normal_scale!r}")
        _set(self, "normal_scale", scale)

    @property
    def has_textures(self) -> bool:
        """Whether a base-colour or normal texture is set."""
        return self.diffuse_texture is not None or self.normal_texture is not None

    def describe(self) -> dict[str, Any]:
        d = {"name": self.name, "ambient": self.ambient.tolist(), "diffuse": self.diffuse.tolist(),
             "specular": self.specular.tolist(), "shininess": self.shininess,
             "diffuse_texture": _file_token(self.diffuse_texture),
             "normal_texture": _file_token(self.normal_texture)}
        if self.normal_scale != 1.0:
            d["normal_scale"] = self.normal_scale
        return d


@dataclass(frozen=True, eq=False)
class MeshObject:
    """One triangle mesh placed in the world.

    Attributes:
        name: unique within a scene.
        positions: ``(V, 3) float64`` object-space vertex positions, finite.
        faces: ``(F, 3) int32`` vertex indices, counter-clockwise seen from the front.
        normals: ``(V, 3) float64`` object-space unit vertex normals.
        uv: ``(V, 2) float64`` texture coordinates (origin bottom-left, as in OBJ/glTF after
            flipping), or ``None``.
        transform: ``(4, 4) float64`` affine model-to-world matrix, invertible.  A mirroring
            transform (negative determinant) is allowed; :meth:`Scene.geometry` then reverses
            the winding so front faces stay counter-clockwise.
        material_index: index into :attr:`Scene.materials`.
        source: the file the mesh came from, for messages, or ``None``.
    """

    name: str
    positions: NDArray[np.float64]
    faces: NDArray[np.int32]
    normals: NDArray[np.float64]
    uv: NDArray[np.float64] | None = None
    transform: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    material_index: int = 0
    source: str | None = None

    def __post_init__(self) -> None:
        label = f"mesh '{self.name}'"
        pos = np.asarray(self.positions, dtype=np.float64)
        faces = np.asarray(self.faces)
        normals = np.asarray(self.normals, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 3 or len(pos) == 0:
            raise SceneError(f"{label}: positions must be (V, 3) with V >= 1, got {pos.shape}", file=self.source)
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0 or not np.issubdtype(faces.dtype, np.integer):
            raise SceneError(f"{label}: faces must be (F, 3) integers with F >= 1, got {faces.shape} {faces.dtype}",
                             file=self.source)
        if faces.min() < 0 or faces.max() >= len(pos):
            raise SceneError(f"{label}: face indices must be in [0, {len(pos)})", file=self.source)
        if normals.shape != pos.shape:
            raise SceneError(f"{label}: normals must have shape {pos.shape}, got {normals.shape}", file=self.source)
        length = np.sqrt(np.einsum("ij,ij->i", normals, normals))  # 5x np.linalg.norm's speed
        if not (np.isfinite(pos).all() and np.all(np.abs(length - 1.0) < 1e-6)):
            raise SceneError(f"{label}: positions must be finite and normals unit length", file=self.source,
                             hint="build meshes from raw arrays with MeshObject.from_arrays, which repairs them")
        _set(self, "positions", _frozen(pos))
        _set(self, "faces", _frozen(faces.astype(np.int32, copy=False)))
        _set(self, "normals", _frozen(normals))
        if self.uv is not None:
            uv = np.asarray(self.uv, dtype=np.float64)
            if uv.shape != (len(pos), 2) or not np.isfinite(uv).all():
                raise SceneError(f"{label}: uv must be finite with shape ({len(pos)}, 2), got {uv.shape}",
                                 file=self.source)
            _set(self, "uv", _frozen(uv))
        m = np.asarray(self.transform, dtype=np.float64)
        if m.shape != (4, 4) or not np.isfinite(m).all():
            raise SceneError(f"{label}: transform must be a finite (4, 4) matrix", file=self.source)
        if not np.array_equal(m[3], [0.0, 0.0, 0.0, 1.0]):
            raise SceneError(f"{label}: transform must be affine (last row [0, 0, 0, 1]), got {m[3].tolist()}",
                             file=self.source)
        flat = flattening_problem(m)
        if flat:
            raise SceneError(f"{label}: transform {flat}", file=self.source, hint="use non-zero scale factors")
        lo, hi = column_bounds(pos)
        corners = np.stack(np.meshgrid(*zip(lo, hi), indexing="ij"), axis=-1).reshape(8, 3)
        far_out = coordinate_problem(corners @ m[:3, :3].T + m[:3, 3])
        if far_out:
            raise SceneError(f"{label}: its transform places it too far out: of its bounding box's corners, {far_out}",
                             file=self.source, hint="scale or translate it less; keep the scene near the origin")
        _set(self, "transform", _frozen(m))
        if isinstance(self.material_index, bool) or not isinstance(self.material_index, (int, np.integer)) \
                or self.material_index < 0:
            raise SceneError(f"{label}: material_index must be an integer >= 0, got {self.material_index!r}")
        _set(self, "material_index", int(self.material_index))

    @classmethod
    def from_arrays(cls, name: str, positions: ArrayLike, faces: ArrayLike, normals: ArrayLike | None = None,
                    uv: ArrayLike | None = None, *, transform: ArrayLike | None = None, material_index: int = 0,
                    source: str | None = None) -> MeshObject:
        """Check and repair raw arrays (:func:`~rendergraph.scene.validate.prepare_mesh`), then build.

        Missing normals become smooth area-weighted vertex normals.  Repairs are reported in
        one :class:`~rendergraph.scene.validate.MeshRepairWarning`; unrepairable data raises
        :class:`~rendergraph.errors.SceneError`.
        """
        m = prepare_mesh(positions, faces, normals, uv, name=name, file=source)
        return cls(name, m.positions, m.faces, m.normals, m.uv,
                   np.eye(4) if transform is None else np.asarray(transform, dtype=np.float64),
                   material_index, source)

    @property
    def world_positions(self) -> NDArray[np.float64]:
        """``(V, 3) float64`` positions in world space."""
        return transforms.transform_points(self.transform, self.positions)[:, :3]

    @property
    def world_normals(self) -> NDArray[np.float64]:
        """``(V, 3) float64`` unit world-space normals (inverse transpose of the transform)."""
        return transforms.transform_normals(self.transform, self.normals)

    def describe(self) -> dict[str, Any]:
        h = hashlib.sha256()
        for a in (self.positions, self.faces, self.normals, self.uv):
            h.update(b"-" if a is None else a.tobytes())
        return {"name": self.name, "arrays": h.hexdigest(), "shape": [len(self.positions), len(self.faces)],
                "uv": self.uv is not None, "transform": self.transform.tolist(),
                "material_index": self.material_index}


@dataclass(frozen=True, eq=False)
class Scene:
    """Everything a render graph renders.

    Attributes:
        camera: the viewpoint and resolution.
        lights: ``tuple[Light, ...]``, possibly empty.
        objects: ``tuple[MeshObject, ...]``, possibly empty; names are unique.
        materials: ``tuple[Material, ...]``; every object's ``material_index`` indexes it.
        source_files: ``((path, sha256_hex), ...)`` of every file read to build the scene
            (scene file, meshes, MTLs, textures, glTF buffers), in reading order.
        name: a label, e.g. ``"teapot"``; may be empty.
    """

    camera: Camera
    lights: tuple[Light, ...] = ()
    objects: tuple[MeshObject, ...] = ()
    materials: tuple[Material, ...] = ()
    source_files: tuple[tuple[str, str], ...] = ()
    name: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.camera, Camera):
            raise SceneError(f"scene camera must be a Camera, got {type(self.camera).__name__}")
        _set(self, "lights", tuple(self.lights))
        _set(self, "objects", tuple(self.objects))
        _set(self, "materials", tuple(self.materials))
        _set(self, "source_files", tuple((str(p), str(h)) for p, h in self.source_files))
        for kind, items, cls in (("lights", self.lights, Light), ("objects", self.objects, MeshObject),
                                 ("materials", self.materials, Material)):
            for i, item in enumerate(items):
                if not isinstance(item, cls):
                    raise SceneError(f"scene {kind}[{i}] must be a {cls.__name__}, got {type(item).__name__}")
        for kind, items in (("object", self.objects), ("material", self.materials)):
            seen: set[str] = set()
            for item in items:
                if item.name in seen:
                    raise SceneError(f"two {kind}s are named '{item.name}'", hint=f"give every {kind} a unique name")
                seen.add(item.name)
        for obj in self.objects:
            if obj.material_index >= len(self.materials):
                raise SceneError(f"mesh '{obj.name}': material_index {obj.material_index} is out of range "
                                 f"({len(self.materials)} materials)", hint="add the material to the scene")

    # -- derived data -------------------------------------------------------------------

    def geometry(self) -> SceneGeometry:
        """All objects flattened into world space (:class:`~rendergraph.scene.geometry.SceneGeometry`).

        Computed on the first call and cached; later calls return the same object, and so do
        those of every scene derived from this one with the same objects (another camera,
        other lights).
        """
        return self._objects_data.geometry

    def geometry_key(self) -> str:
        """``geometry().content_key()``, computed without flattening (and shared like it)."""
        return self._objects_data.key

    @cached_property
    def _objects_data(self) -> _ObjectsData:
        return _ObjectsData(self.objects)

    def part_key(self, part: str) -> str:
        """The content key of one part of the scene (:mod:`rendergraph.scene.parts`):
        ``"geometry"``, ``"materials"``, ``"lights"``, ``"light_poses"``, ``"camera"``,
        ``"light:NAME"`` or ``"light_pose:NAME"``.  Computed once per scene; a derived scene
        keeps the keys of the parts it did not change."""
        keys = self._part_keys
        k = keys.get(part)
        if k is None:
            parent = self.__dict__.get("_derived_from")
            if parent is not None and not _touches(parent[1], part):
                k = parent[0].part_key(part)  # kept (and computed, once) on the scene derived from
            else:
                k = scene_part_key(self, part)
            keys[part] = k
        return k

    @cached_property
    def _part_keys(self) -> dict[str, str]:
        return {}

    def part_view(self, parts: frozenset[str], reader: str) -> SceneView:
        """This scene as a pass that declared ``parts`` sees it (:class:`~rendergraph.scene.parts.SceneView`);
        ``reader`` names the pass in errors."""
        return SceneView(self, parts, reader)

    def material_textures(self) -> MaterialTextures | None:
        """Every material's textures, decoded now (:func:`rendergraph.scene.textures.material_textures`);
        ``None`` when no material has one."""
        return material_textures(self)

    def content_key(self) -> str:
        """sha256 hex digest of the scene's content, stable across processes and machines.

        Covers the canonical description of camera, lights, materials and objects (mesh arrays
        included) and the bytes of every file in :attr:`source_files`, so editing any file the
        scene was read from changes the key, while moving the files does not.
        """
        return self._content_key

    @cached_property
    def _content_key(self) -> str:
        # From the parts' keys, which together cover every object, material, light and the
        # camera, so a scene derived with another camera hashes its meshes no more.
        desc = {
            "format": "rendergraph.scene.key/2",
            "parts": {p: self.part_key(p) for p in ("geometry", "materials", "lights", "camera", "window")},
            "files": [h for _, h in self.source_files],
        }
        return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()

    def material_of(self, obj: MeshObject | int) -> Material:
        """The material of an object (or of ``objects[i]``)."""
        o = self.objects[obj] if isinstance(obj, int) else obj
        return self.materials[o.material_index]

    def bounds(self) -> NDArray[np.float64]:
        """``(2, 3) float64`` world-space ``[min, max]`` corners of all objects."""
        return self.geometry().bounds()

    # -- derived scenes -----------------------------------------------------------------

    def _derive(self, **changes: Any) -> Scene:
        new = dataclasses.replace(self, **changes)
        if "objects" not in changes:
            # The flattened geometry and its key do not depend on the camera or the lights:
            # one holder, filled lazily, serves this scene and every scene derived from it.
            new.__dict__["_objects_data"] = self._objects_data
        # The parts a change leaves alone keep their keys: asked of the new scene, they are
        # answered by this one (so a turntable's frames share one hash of the meshes).
        new.__dict__["_derived_from"] = (self, frozenset(changes))
        return new

    def with_camera(self, camera: Camera | None = None, /, **changes: Any) -> Scene:
        """This scene seen through ``camera``, or through the current camera with ``changes``.

        Example: ``scene.with_camera(fov_y_deg=30, position=(0, 2, 8))``.
        """
        if camera is not None and changes:
            raise TypeError("pass a Camera or keyword changes, not both")
        return self._derive(camera=camera if camera is not None else dataclasses.replace(self.camera, **changes))

    def with_resolution(self, width: int, height: int) -> Scene:
        """This scene rendered at ``width x height`` pixels."""
        return self._derive(camera=self.camera.with_resolution(width, height))

    def with_window(self, window: tuple[int, int, int, int] | None) -> Scene:
        """This scene rendering only the pixels ``window = (x0, y0, w, h)`` of its camera's
        image (a screen tile; :attr:`Camera.window`)."""
        return self._derive(camera=self.camera.with_window(window))

    def with_lights(self, lights: tuple[Light, ...] | list[Light]) -> Scene:
        """This scene with ``lights`` instead of its own."""
        return self._derive(lights=tuple(lights))

    def __repr__(self) -> str:
        return (f"Scene({self.name!r}, {len(self.objects)} objects, {len(self.lights)} lights, "
                f"{len(self.materials)} materials, {self.camera.width}x{self.camera.height})")


#: Which parts a change of each Scene field can change.
_FIELD_PARTS: dict[str, tuple[str, ...]] = {
    "camera": ("camera", "window"),
    "lights": ("lights", "light_poses", "light", "light_pose"),
    "materials": ("materials",),
    "objects": ("geometry", "materials"),  # the material assignment is the objects'
}


def _touches(fields: frozenset[str], part: str) -> bool:
    """Whether changing ``fields`` of a scene can change ``part``'s key (unknown fields: yes)."""
    family = part.partition(":")[0]
    return any(family in _FIELD_PARTS.get(f, (family,)) for f in fields)


class _ObjectsData:
    """What a scene derives from its objects alone, computed on first use and shared by the
    scenes derived from it with the same objects."""

    def __init__(self, objects: tuple[MeshObject, ...]) -> None:
        self.objects = objects

    @cached_property
    def key(self) -> str:
        if "geometry" in self.__dict__:
            return self.geometry.content_key()
        return objects_key(self.objects)

    @cached_property
    def geometry(self) -> SceneGeometry:
        geometry = flatten(self.objects)
        if "key" in self.__dict__:
            geometry.__dict__["_content_key"] = self.key  # the same digest, hashed once
        return geometry


def file_sha256(path: str | Path) -> str:
    """sha256 hex digest of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _file_token(path: Path | Texture | None) -> str | None:
    """A texture by content where it exists (so keys survive moving the files), else by path."""
    if path is None:
        return None
    if isinstance(path, Texture):
        return "texture:" + path.content_key
    try:
        return "sha256:" + file_sha256(path)
    except OSError:
        return "path:" + str(path)
