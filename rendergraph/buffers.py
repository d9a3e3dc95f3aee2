"""Typed buffers: what flows along a graph edge, and when one end satisfies the other.

An image buffer is an ``(H, W, C)`` numpy array, channels last even when ``C == 1``, described
by a :class:`BufferSpec` (dtype, channel count, semantic meaning, coordinate space).  Things
that are not images -- the scene, a light's shadow map with its matrices -- are
:class:`ResourceSpec` values naming a Python type.

An edge is valid only when the producer's spec *satisfies* the consumer's: same dtype, same
channel count, same meaning, same space.  A consumer may leave any of channels, semantic or
space open (``None`` / ``"any"``) to accept a family, e.g. a blur that takes any
``float32x1``.  A change of space or precision is always an explicit pass, never a silent
cast.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

#: Meanings a buffer can carry.  Extend with :func:`register_semantic` in a plugin.
SEMANTICS: dict[str, str] = {
    "depth": "linear view depth: positive distance along the view axis; +inf where empty",
    "ndc_depth": "NDC z in [-1, 1] of the nearest fragment; +inf where empty",
    "position": "3-D position",
    "normal": "unit surface normal (zero where empty)",
    "tangent": "unit tangent xyz and handedness w",
    "albedo": "linear diffuse reflectance",
    "specular": "linear specular reflectance",
    "shininess": "Phong exponent",
    "ao": "ambient accessibility in [0, 1]; 1 = unoccluded",
    "visibility": "light visibility in [0, 1]; 1 = fully lit",
    "color": "linear HDR radiance (RGB)",
    "srgb": "display-encoded sRGB colour",
    "mask": "coverage in [0, 1]",
    "uv": "texture coordinates",
    "id": "integer object/material/face id; -1 where empty",
    "lines": "line coverage in [0, 1]",
    "scalar": "any scalar field",
}

#: Coordinate spaces (see docs/conventions.md).
SPACES: dict[str, str] = {
    "view": "camera at origin looking down -Z, +Y up",
    "world": "scene space, right-handed, +Y up",
    "object": "a mesh's own space",
    "light": "a light's view space",
    "screen": "pixels, origin top-left, y down, centres at +0.5",
    "tangent": "per-pixel tangent frame (T, B, N)",
    "none": "no spatial meaning (colours, masks, scalars)",
}

DTYPES = ("float32", "float16", "uint8", "int32", "uint32")

#: Conventional channel suffixes per semantic, used for EXR channel names (``normal.X``).
CHANNEL_NAMES: dict[str, tuple[str, ...]] = {
    "depth": ("Z",),
    "ndc_depth": ("Z",),
    "position": ("X", "Y", "Z"),
    "normal": ("X", "Y", "Z"),
    "tangent": ("X", "Y", "Z", "W"),
    "albedo": ("R", "G", "B", "A"),
    "specular": ("R", "G", "B", "A"),
    "color": ("R", "G", "B", "A"),
    "srgb": ("R", "G", "B", "A"),
    "uv": ("U", "V"),
}

ANY = "any"


def register_semantic(name: str, description: str, channel_names: tuple[str, ...] | None = None) -> None:
    """Add a buffer meaning (for third-party passes); re-registering the same name is a no-op."""
    SEMANTICS.setdefault(name, description)
    if channel_names:
        CHANNEL_NAMES.setdefault(name, channel_names)


@dataclass(frozen=True)
class BufferSpec:
    """Type of an ``(H, W, C)`` image buffer.

    Attributes:
        dtype: one of :data:`DTYPES`.
        channels: ``C``; ``None`` in a consumer's spec accepts any count.
        semantic: a key of :data:`SEMANTICS`, or ``"any"`` (consumers only).
        space: a key of :data:`SPACES`, or ``"any"`` (consumers only).
        allow_inf: whether ``+inf`` is a legal value (depth background).  NaN never is.
    """

    dtype: str
    channels: int | None
    semantic: str
    space: str = "none"
    allow_inf: bool = False

    kind: ClassVar[str] = "buffer"

    def __post_init__(self) -> None:
        if self.dtype not in DTYPES:
            raise ValueError(f"unknown buffer dtype {self.dtype!r}; use one of {', '.join(DTYPES)}")
        if self.channels is not None and not (isinstance(self.channels, int) and 1 <= self.channels <= 16):
            raise ValueError(f"buffer channels must be an int in 1..16 or None, got {self.channels!r}")
        if self.semantic != ANY and self.semantic not in SEMANTICS:
            raise ValueError(f"unknown buffer semantic {self.semantic!r}; known: {', '.join(sorted(SEMANTICS))}")
        if self.space != ANY and self.space not in SPACES:
            raise ValueError(f"unknown buffer space {self.space!r}; known: {', '.join(sorted(SPACES))}")

    @property
    def is_concrete(self) -> bool:
        """True when nothing is left open; every pass output must be concrete."""
        return self.channels is not None and self.semantic != ANY and self.space != ANY

    def satisfies(self, required: TypeSpec) -> bool:
        """Whether a buffer of this spec may feed an input that requires ``required``."""
        if not isinstance(required, BufferSpec):
            return False
        return (
            self.dtype == required.dtype
            and (required.channels is None or self.channels == required.channels)
            and (required.semantic == ANY or self.semantic == required.semantic)
            and (required.space == ANY or self.space == required.space)
            and (required.allow_inf or not self.allow_inf)
        )

    def describe(self) -> str:
        """Compact form used in messages: ``float32x3 normal/view``."""
        ch = "N" if self.channels is None else str(self.channels)
        inf = " (+inf allowed)" if self.allow_inf else ""
        return f"{self.dtype}x{ch} {self.semantic}/{self.space}{inf}"

    def with_(self, **changes: Any) -> BufferSpec:
        """A copy with some fields changed (for deriving output specs from input specs)."""
        from dataclasses import replace

        return replace(self, **changes)

    def channel_names(self, port: str) -> list[str]:
        """EXR channel names for this buffer on ``port``: ``normal.X``, ``depth.Z``, ``ao.Y``."""
        assert self.channels is not None
        suffixes = CHANNEL_NAMES.get(self.semantic, ())
        if self.channels == 1 and not suffixes:
            suffixes = ("Y",)
        if len(suffixes) < self.channels:
            suffixes = tuple(f"c{i}" for i in range(self.channels))
        return [f"{port}.{s}" for s in suffixes[: self.channels]]

    def check_array(self, value: Any) -> str | None:
        """Return why ``value`` is not a valid buffer of this spec, or ``None`` if it is."""
        if not isinstance(value, np.ndarray):
            return f"expected a numpy array, got {type(value).__name__}"
        if value.ndim != 3:
            return f"expected an (H, W, C) array, got shape {value.shape}"
        if self.channels is not None and value.shape[2] != self.channels:
            return f"expected {self.channels} channels, got shape {value.shape}"
        if value.dtype != np.dtype(self.dtype):
            return f"expected dtype {self.dtype}, got {value.dtype}"
        if value.dtype.kind == "f":
            # Fast, exact path: min and max propagate NaN, and -inf / +inf can only hide in
            # them. Only a bad buffer pays for the element-wise count that the message gives.
            if value.size == 0:
                return None
            lo, hi = value.min(), value.max()
            if not (np.isnan(lo) or np.isnan(hi) or lo == -np.inf or (hi == np.inf and not self.allow_inf)):
                return None
            if self.allow_inf:
                bad = int(np.count_nonzero(np.isnan(value) | np.isneginf(value)))
                what = "NaN or -inf"
            else:
                bad = int(value.size - np.count_nonzero(np.isfinite(value)))
                what = "NaN or Inf"
            if bad:
                return f"{bad} {what} value(s) in the buffer"
        return None

    def to_json(self) -> dict[str, Any]:
        return {"kind": "buffer", "dtype": self.dtype, "channels": self.channels, "semantic": self.semantic,
                "space": self.space, "allow_inf": self.allow_inf}


@dataclass(frozen=True)
class ResourceSpec:
    """Type of a non-image value exchanged between passes (scene, camera, shadow map).

    Attributes:
        name: the resource kind, e.g. ``"scene"`` or ``"shadow_map"``.
        python_type: the class values must be instances of (checked after each run).
        doc: one line for ``rendergraph passes``.

    ``python_type`` may be given as ``"module:Class"`` (see :attr:`type`).

    A resource class may implement ``to_payload() -> (dict[str, ndarray], dict)`` and a
    classmethod ``from_payload(arrays, meta)``; then it can be cached on disk and dumped to
    EXR.  Without them it lives only in memory.

    **Parted resources.**  A resource made of independent parts (the scene: geometry,
    materials, lights, camera) names them in ``parts``, and in ``qualified`` the families of
    parts that take a qualifier after a colon (``"light_pose:sun"``: one light's pose).  A
    consumer's input then declares the parts it reads (``Input(SCENE, reads=("geometry",))``)
    and its cache key covers only those.  Values of a parted resource implement
    ``part_key(part) -> str`` (the content key of one part, cheap after the first call) and
    ``part_view(parts, reader) -> view`` (the value as seen by a pass that declared
    ``parts``: reading any other part raises).
    """

    name: str
    python_type: type | str = field(compare=False)
    doc: str = field(default="", compare=False)
    parts: tuple[str, ...] = field(default=(), compare=False)
    qualified: tuple[str, ...] = field(default=(), compare=False)
    #: For the memory estimate (:mod:`rendergraph.estimate`): bytes per pixel of the frame a
    #: value of this kind covers (a shadow map's float32 depth: 4), and whether the frame of a
    #: value is the frame of the images rendered from it (the scene: its camera's resolution).
    bytes_per_pixel: float = field(default=0.0, compare=False)
    gives_frame: bool = field(default=False, compare=False)

    kind: ClassVar[str] = "resource"
    is_concrete: ClassVar[bool] = True

    @property
    def type(self) -> type:
        """The class values must be instances of; a ``"module:Class"`` string is imported on
        first use, so the framework can name the built-in resources without importing the
        render math or scene modules that define them."""
        t = self.python_type
        if isinstance(t, str):
            module, _, qualname = t.partition(":")
            obj: Any = importlib.import_module(module)
            for part in qualname.split("."):
                obj = getattr(obj, part)
            object.__setattr__(self, "python_type", obj)
            t = obj
        return t

    def satisfies(self, required: TypeSpec) -> bool:
        return isinstance(required, ResourceSpec) and required.name == self.name

    def check_part(self, part: str) -> str | None:
        """Why ``part`` is not a part of this resource, or ``None`` if it is one (a plain
        part, or ``family:qualifier`` for a family in :attr:`qualified`)."""
        if not self.parts:
            return f"resource {self.name} has no parts"
        if not isinstance(part, str):
            return f"a part name is a string, got {part!r}"
        family, colon, qualifier = part.partition(":")
        if colon and family in self.qualified:
            return None if qualifier else f"part {part!r} lacks its qualifier after the colon"
        if not colon and part in self.parts:
            return None
        known = ", ".join([*self.parts, *(f"{q}:NAME" for q in self.qualified)])
        return f"resource {self.name} has no part {part!r}; its parts are {known}"

    def describe(self) -> str:
        return f"resource {self.name}"

    def check_array(self, value: Any) -> str | None:
        if not isinstance(value, self.type):
            return f"expected a {self.type.__name__}, got {type(value).__name__}"
        return None

    @property
    def serializable(self) -> bool:
        return hasattr(self.type, "to_payload") and hasattr(self.type, "from_payload")

    def to_json(self) -> dict[str, Any]:
        return {"kind": "resource", "name": self.name}


TypeSpec = BufferSpec | ResourceSpec


def spec_from_json(data: dict[str, Any], resources: dict[str, ResourceSpec] | None = None) -> TypeSpec:
    """Inverse of ``to_json`` (resources are looked up by name in ``resources``)."""
    if data.get("kind") == "resource":
        if not resources or data["name"] not in resources:
            raise ValueError(f"unknown resource kind {data.get('name')!r}")
        return resources[data["name"]]
    return BufferSpec(dtype=data["dtype"], channels=data["channels"], semantic=data["semantic"],
                      space=data["space"], allow_inf=bool(data.get("allow_inf", False)))


# Specs used by the built-in passes, named once so every pass agrees on them.
DEPTH = BufferSpec("float32", 1, "depth", "view", allow_inf=True)
POSITION_VIEW = BufferSpec("float32", 3, "position", "view")
NORMAL_VIEW = BufferSpec("float32", 3, "normal", "view")
ALBEDO = BufferSpec("float32", 3, "albedo")
SPECULAR = BufferSpec("float32", 3, "specular")
SHININESS = BufferSpec("float32", 1, "shininess")
AO = BufferSpec("float32", 1, "ao")
VISIBILITY = BufferSpec("float32", 1, "visibility")
COLOR = BufferSpec("float32", 3, "color")
SRGB8 = BufferSpec("uint8", 3, "srgb")
MASK = BufferSpec("float32", 1, "mask")
UV = BufferSpec("float32", 2, "uv")
OBJECT_ID = BufferSpec("int32", 1, "id")
TANGENT_VIEW = BufferSpec("float32", 4, "tangent", "view")
LINES = BufferSpec("float32", 1, "lines")
#: Largest linear colour (or colour factor) a parameter may give.  Colour buffers are float32
#: (largest 3.4e38): 1e6 leaves room for a product of two colours (composite ``multiply``) and
#: for +20 stops of exposure (another 1e6) without overflowing.
MAX_COLOR = 1e6
#: The ``range`` of a linear-RGB colour parameter.
COLOR_RANGE = (0.0, MAX_COLOR)
#: Consumer specs that accept a family.
VISIBILITY_ANY = BufferSpec("float32", None, "visibility")
COVERAGE = BufferSpec("float32", 1, "any", "any")

# Resources shared by the built-in passes. Their classes are named, not imported: the
# framework knows the names, the scene and render packages define the types.
#: The scene's parts (see :mod:`rendergraph.scene.parts`): ``geometry`` (meshes, transforms
#: and what is derived from them), ``materials`` (materials, textures and which object has
#: which), ``lights`` (every field of every light), ``light_poses`` (every light's kind,
#: position, direction, cone and ``casts_shadows``, not its colour), ``camera`` (pose,
#: projection, resolution), ``window`` (the camera's rendered pixels, a screen tile);
#: ``light:NAME`` and ``light_pose:NAME`` are one light's.
SCENE = ResourceSpec("scene", "rendergraph.scene.model:Scene", doc="camera, lights, materials and meshes",
                     parts=("geometry", "materials", "lights", "light_poses", "camera", "window"),
                     qualified=("light", "light_pose"), gives_frame=True)
SHADOW_MAP = ResourceSpec("shadow_map", "rendergraph.render.shadow_map:ShadowMap",
                          doc="light-space linear depth (R, R) and the light's view and projection", bytes_per_pixel=4.0)
CRYPTOMATTE = ResourceSpec("cryptomatte", "rendergraph.render.cryptomatte:Cryptomatte",
                           doc="ranked (id, coverage) pairs of object or material names (Cryptomatte)")
