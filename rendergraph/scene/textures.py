"""Textures as a scene loads them: decoded images with box-filtered mip pyramids.

* **Decoding** (Pillow): every image becomes linear ``float32`` RGB in ``[0, 1]``.  Base
  colour images are sRGB-encoded and decoded with the exact IEC 61966-2-1 curve
  (:func:`rendergraph.imageio.srgb_to_linear`); normal maps are data and kept linear.  Alpha
  is dropped (rendergraph has no transparency); 16-bit and float images keep their precision;
  a single-channel image in a normal-map slot is a height (bump) map and is converted to a
  tangent-space normal map (:func:`height_to_normal_map`).
* **Mip pyramid** (:func:`build_mips`): level ``k + 1`` has ``max(1, floor(n / 2))`` texels
  along each axis of level ``k``, each the exact area average of the level-``k`` texels its
  footprint covers (a box filter; for odd sizes the footprint is ``n / m`` texels wide and
  the texels it cuts are weighted by the fraction covered), down to ``1 x 1``.  The mean of
  every level equals the mean of the image.
* **Loading** (:func:`load_texture`, :meth:`Texture.from_bytes`): decoded textures are kept in
  the process memo (:data:`rendergraph.memo.MEMO`, kind ``"texture"``), by file version or by
  the bytes' digest, so a scene loaded and checked once is not decoded again by every render.
* **Missing textures** (:class:`TexturePolicy`): one scene load either fails on the first
  unusable texture or renders the flat colour with one :class:`TextureFallbackWarning`.
* **Materials** (:func:`material_textures`): every texture of a scene's materials, decoded,
  indexed per material -- what the G-buffer samples.

Sampling, level of detail and uv derivatives are render math, in
:mod:`rendergraph.render.texture`; normal mapping is in :mod:`rendergraph.render.normal_map`.
"""

from __future__ import annotations

import hashlib
import io
import re
import warnings
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from PIL import Image

from rendergraph.errors import SceneError, SceneFileNotFoundError
from rendergraph.imageio import srgb_to_linear
from rendergraph.memo import MEMO
from rendergraph.render.texture import WRAP_MODES, pack_levels, sample
from rendergraph.warn import RenderGraphWarning

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from rendergraph.scene.model import Material, Scene

__all__ = [
    "GLTF_WRAP",
    "MISSING_TEXTURE_MODES",
    "MaterialTextures",
    "TextureDecodeError",
    "TexturePolicy",
    "Texture",
    "TextureFallbackWarning",
    "build_mips",
    "decode_image",
    "height_to_normal_map",
    "load_texture",
    "material_textures",
]

#: glTF sampler ``wrapS`` / ``wrapT`` codes.
GLTF_WRAP = {10497: "repeat", 33071: "clamp", 33648: "mirror"}


class TextureFallbackWarning(RenderGraphWarning):
    """Textures that could not be used were replaced by their material's flat colour.

    Issued once per scene load (``"missing_textures": "flat"``), listing every texture.
    """


# -- decoding --------------------------------------------------------------------------------


def decode_image(image: Any) -> NDArray[np.float64]:
    """A Pillow image as ``(H, W, C) float64`` in ``[0, 1]``, still in its file's encoding.

    ``C`` is 1 for greyscale images (``1``, ``L``, ``LA``, ``I``, ``I;16``, ``F``) and 3
    otherwise; alpha is dropped.  16-bit images are divided by 65535; float (``F``) images
    are taken as they are, clipped to ``[0, 1]``.
    """
    mode = image.mode
    if mode in ("I;16", "I;16L", "I;16B", "I;16N"):
        a = np.asarray(image, dtype=np.float64) / 65535.0
    elif mode == "I":
        a = np.clip(np.asarray(image, dtype=np.float64), 0.0, 65535.0) / 65535.0
    elif mode == "F":
        a = np.nan_to_num(np.asarray(image, dtype=np.float64), nan=0.0, posinf=1.0, neginf=0.0)
        a = np.clip(a, 0.0, 1.0)
    elif mode in ("1", "L", "LA", "La"):
        a = np.asarray(image.convert("L"), dtype=np.float64) / 255.0
    else:  # RGB, RGBA, P, PA, CMYK, YCbCr, ...: Pillow converts
        a = np.asarray(image.convert("RGB"), dtype=np.float64) / 255.0
    if a.ndim == 2:
        a = a[..., None]
    return np.ascontiguousarray(a)


class TextureDecodeError(SceneError):
    """Pillow cannot decode an image; ``reason`` holds its explanation."""

    def __init__(self, name: str, reason: str) -> None:
        self.reason = reason
        super().__init__(f"cannot read texture '{name}' ({reason})", file=name, hint="re-save it as PNG or JPEG")


def _open(data: bytes, name: str) -> NDArray[np.float64]:
    """Decode an image's bytes; any failure is a :class:`TextureDecodeError` naming it."""
    try:
        with Image.open(io.BytesIO(data)) as img:
            img.load()
            return decode_image(img)
    except Exception as exc:  # Pillow raises UnidentifiedImageError, OSError, SyntaxError, ...
        # Pillow names the in-memory stream it was given ("<_io.BytesIO object at 0x...>"): noise.
        reason = re.sub(r"\s*<_io\.BytesIO object at 0x[0-9a-fA-F]+>", "", str(exc)) or "unknown format"
        raise TextureDecodeError(name, f"{type(exc).__name__}: {reason}") from None


def height_to_normal_map(height: NDArray[np.float64], *, wrap: tuple[str, str] = ("repeat", "repeat")
                         ) -> NDArray[np.float64]:
    """A tangent-space normal map from a height map, encoded like a normal-map image.

    Args:
        height: ``(H, W) or (H, W, 1)`` heights in ``[0, 1]``, row 0 at the top (v = 1).
        wrap: how the edges continue (``repeat`` wraps around; otherwise edges are clamped).

    Returns:
        ``(H, W, 3) float64`` in ``[0, 1]``: ``0.5 + 0.5 * n`` with
        ``n = normalize(-dh/du, -dh/dv, 1)``, derivatives in height units per **texel**
        (central differences; ``dh/dv`` is minus the row difference since v grows upward).
        A material's ``normal_scale`` then scales the slopes, as for any normal map.
    """
    h = np.asarray(height, dtype=np.float64).reshape(height.shape[0], height.shape[1])

    def shifted(axis: int, step: int, mode: str) -> NDArray[np.float64]:
        if mode == "repeat":
            return np.roll(h, -step, axis=axis)
        n = h.shape[axis]
        idx = np.clip(np.arange(n) + step, 0, n - 1)
        return np.take(h, idx, axis=axis)

    dx = 0.5 * (shifted(1, 1, wrap[0]) - shifted(1, -1, wrap[0]))
    dy_rows = 0.5 * (shifted(0, 1, wrap[1]) - shifted(0, -1, wrap[1]))
    n = np.stack([-dx, dy_rows, np.ones_like(h)], axis=-1)  # dh/dv = -dh/drow
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return 0.5 + 0.5 * n


# -- mip pyramid -----------------------------------------------------------------------------


def _box_weights(n: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Source indices ``(m, 3)`` and weights ``(m, 3)`` of an exact-area halving of ``n`` texels."""
    m = max(1, n // 2)
    i = np.arange(m)[:, None]
    k = (i * n) // m + np.arange(3)[None, :]  # the <= 3 source texels dest texel i can touch
    # In units of 1/m source texels: dest i spans [i n, (i + 1) n], source k spans [k m, (k + 1) m].
    overlap = np.minimum((i + 1) * n, (k + 1) * m) - np.maximum(i * n, k * m)
    overlap = np.maximum(overlap, 0)
    weights = overlap / float(n)
    return np.minimum(k, n - 1), weights


def _halve(a: NDArray[np.float64], axis: int) -> NDArray[np.float64]:
    n = a.shape[axis]
    if n == 1:
        return a
    idx, w = _box_weights(n)
    shape = [1] * a.ndim
    shape[axis] = idx.shape[0]
    out = np.zeros(a.shape[:axis] + (idx.shape[0],) + a.shape[axis + 1:])
    for t in range(3):
        out += np.take(a, idx[:, t], axis=axis) * w[:, t].reshape(shape)
    return out


def build_mips(image: ArrayLike) -> tuple[NDArray[np.float32], ...]:
    """The box-filtered mip pyramid of ``(H, W, C)`` ``image``, level 0 first, down to ``1 x 1``.

    Each level is computed in float64 from the float64 level above it and stored as float32.
    Sizes: ``(H, W)``, ``(max(1, H // 2), max(1, W // 2))``, ... (``floor(log2(max(H, W))) + 1``
    levels).
    """
    a = np.asarray(image, dtype=np.float64)
    if a.ndim != 3 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"image must be (H, W, C) with H, W >= 1, got shape {a.shape}")
    levels = [a.astype(np.float32)]
    while a.shape[0] > 1 or a.shape[1] > 1:
        a = _halve(_halve(a, 1), 0)
        levels.append(a.astype(np.float32))
    return tuple(levels)


# -- the texture -----------------------------------------------------------------------------


def _check_wrap(wrap: str | tuple[str, str] | list[str]) -> tuple[str, str]:
    pair = (wrap, wrap) if isinstance(wrap, str) else tuple(wrap)
    if len(pair) != 2 or any(w not in WRAP_MODES for w in pair):
        raise ValueError(f"wrap must be one of {', '.join(WRAP_MODES)} or a (u, v) pair of them, got {wrap!r}")
    return (str(pair[0]), str(pair[1]))


@dataclass(frozen=True, eq=False)
class Texture:
    """A decoded image with its mip pyramid, ready to sample.

    Attributes:
        levels: the pyramid, ``levels[0]`` full size; each ``(h_k, w_k, 3) float32``, linear,
            read-only (:func:`build_mips`); views into :attr:`packed`.
        wrap: ``(u, v)`` wrap modes, each one of
            :data:`~rendergraph.render.texture.WRAP_MODES`.
        name: where it came from (a file, ``model.glb: images[2]``), for messages.
        colorspace: how the source was encoded: ``"srgb"`` (decoded) or ``"linear"``.
        source_key: sha256 of the source bytes where known; the content key otherwise hashes
            the pixels.

    Build one with :meth:`from_array`, :meth:`from_bytes` or :func:`load_texture`.
    """

    levels: tuple[NDArray[np.float32], ...]
    wrap: tuple[str, str] = ("repeat", "repeat")
    name: str = ""
    colorspace: str = "linear"
    source_key: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "wrap", _check_wrap(self.wrap))
        levels = tuple(self.levels)
        if not levels:
            raise ValueError("a texture needs at least one level")
        h, w = levels[0].shape[:2]
        for k, lvl in enumerate(levels):
            if lvl.ndim != 3 or lvl.shape[2] != 3 or lvl.dtype != np.float32:
                raise ValueError(f"texture level {k} must be (h, w, 3) float32, got {lvl.dtype} {lvl.shape}")
            if lvl.shape[:2] != (h, w):
                raise ValueError(f"texture level {k} is {lvl.shape[:2]}, expected {(h, w)}")
            h, w = max(1, h // 2), max(1, w // 2)
        # One read-only buffer in the sampler's layout; the levels are views of it, so a
        # sampled texture holds its texels once.
        data, table = pack_levels(levels)
        object.__setattr__(self, "_packed", (data, table))
        object.__setattr__(self, "levels", tuple(data[o:o + lh * lw * 3].reshape(lh, lw, 3) for o, lh, lw in table))

    @classmethod
    def from_array(cls, image: ArrayLike, *, wrap: str | tuple[str, str] = "repeat", name: str = "",
                   colorspace: str = "linear", source_key: str | None = None) -> Texture:
        """A texture from a linear ``(H, W, 3)``, ``(H, W, 1)`` or ``(H, W)`` image (values as given).

        Grey images are repeated into three channels.  Non-finite values are an error.
        """
        a = np.asarray(image, dtype=np.float64)
        if a.ndim == 2:
            a = a[..., None]
        if a.ndim != 3 or a.shape[2] not in (1, 3):
            raise ValueError(f"texture image must be (H, W), (H, W, 1) or (H, W, 3), got shape {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"texture image {name!r} has NaN or Inf values")
        if a.shape[2] == 1:
            a = np.repeat(a, 3, axis=2)
        return cls(build_mips(a), wrap=_check_wrap(wrap), name=name, colorspace=colorspace, source_key=source_key)

    @classmethod
    def from_bytes(cls, data: bytes, *, srgb: bool, normal_map: bool = False,
                   wrap: str | tuple[str, str] = "repeat", name: str = "") -> Texture:
        """Decode image bytes (PNG, JPEG, ... anything Pillow reads); see :func:`load_texture`.

        Kept in the process memo by the bytes' sha256, the decoding and ``name``, so loading a
        glTF again after an edit to its buffers does not decode its unchanged images again.
        """
        wrap_pair = _check_wrap(wrap)
        digest = hashlib.sha256(data).hexdigest()
        key = ("bytes", digest, bool(srgb) and not normal_map, bool(normal_map), wrap_pair, name)
        return MEMO.get_or_build("texture", key, lambda: _texture_from_pixels(
            _open(data, name), srgb=srgb, normal_map=normal_map, wrap=wrap_pair, name=name, source_key=digest))

    @property
    def height(self) -> int:
        return int(self.levels[0].shape[0])

    @property
    def width(self) -> int:
        return int(self.levels[0].shape[1])

    @property
    def n_levels(self) -> int:
        return len(self.levels)

    @cached_property
    def content_key(self) -> str:
        """sha256 over the source (or the pixels), the wrap modes and the colour space."""
        h = hashlib.sha256()
        if self.source_key is not None:
            h.update(self.source_key.encode())
        else:
            h.update(str(self.levels[0].shape).encode())
            h.update(self.levels[0].tobytes())
        h.update(f"{self.wrap}{self.colorspace}".encode())
        return h.hexdigest()

    @property
    def packed(self) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
        """All levels in one flat array and their ``(levels, 3)`` table, as
        :func:`~rendergraph.render.texture.pack_levels` lays them out for the sampler."""
        return self._packed  # type: ignore[attr-defined]

    @property
    def nbytes(self) -> int:
        """Bytes of texel data held (all levels)."""
        return int(self.packed[0].nbytes)

    def sample(self, uv: ArrayLike, lod: ArrayLike | float = 0.0) -> NDArray[np.float32]:
        """Trilinear samples at ``uv`` ``(..., 2)`` with level of detail ``lod`` (``(...)`` or a scalar).

        Returns ``(..., 3) float32``.  See :func:`rendergraph.render.texture.sample` for the rules.
        """
        uv_a = np.asarray(uv, dtype=np.float64)
        lead = uv_a.shape[:-1]
        flat_uv = uv_a.reshape(1, -1, 2)
        flat_lod = np.broadcast_to(np.asarray(lod, dtype=np.float64), lead).reshape(1, -1)
        return sample(self, flat_uv, flat_lod).reshape(lead + (3,))

    def __repr__(self) -> str:
        return (f"Texture({self.name!r}, {self.width}x{self.height}, {self.n_levels} levels, "
                f"wrap={self.wrap}, {self.colorspace})")


def _texture_from_pixels(pixels: NDArray[np.float64], *, srgb: bool, normal_map: bool, wrap: tuple[str, str],
                         name: str, source_key: str | None) -> Texture:
    if normal_map:
        colorspace = "linear"
        if pixels.shape[2] == 1:  # a bump (height) map: derive the normal map it implies
            pixels = height_to_normal_map(pixels, wrap=wrap)
    else:
        colorspace = "srgb" if srgb else "linear"
        if srgb:
            pixels = srgb_to_linear(pixels)
    return Texture.from_array(pixels, wrap=wrap, name=name, colorspace=colorspace, source_key=source_key)


def load_texture(path: str | Path, *, srgb: bool, normal_map: bool = False,
                 wrap: str | tuple[str, str] = "repeat") -> Texture:
    """Decode an image file into a :class:`Texture`, kept in the process memo per file version.

    The memo key is the file's resolved path, mtime and size and how it is decoded; the file
    is stat'ed on every call, so an edited file is decoded again and a deleted one is an error
    even while its old texture is held.

    Args:
        path: PNG, JPEG, TGA, BMP, TIFF, ... (anything Pillow reads).
        srgb: decode the sRGB transfer function (base colour); ``False`` keeps values linear.
        normal_map: the image is a tangent-space normal map (always linear); a single-channel
            image is taken as a height map and converted (:func:`height_to_normal_map`).
        wrap: wrap mode, or a ``(u, v)`` pair.

    Raises:
        SceneFileNotFoundError: the file does not exist.
        SceneError: Pillow cannot decode it (the message names the file and the reason).
    """
    p = Path(path)
    wrap_pair = _check_wrap(wrap)
    try:
        st = p.stat()
    except OSError:
        raise SceneFileNotFoundError(f"texture '{p}' not found", file=str(p), hint="check the path") from None
    key = ("file", str(p.resolve()), st.st_mtime_ns, st.st_size, bool(srgb) and not normal_map, bool(normal_map),
           wrap_pair)

    def decode() -> Texture:
        try:
            data = p.read_bytes()
        except OSError as exc:
            raise TextureDecodeError(str(p), str(exc)) from None
        return _texture_from_pixels(_open(data, str(p)), srgb=srgb, normal_map=normal_map, wrap=wrap_pair,
                                    name=str(p), source_key=hashlib.sha256(data).hexdigest())

    return MEMO.get_or_build("texture", key, decode)


#: What a scene load does with a texture it cannot use: raise, or render the flat colour.
MISSING_TEXTURE_MODES = ("error", "flat")


class TexturePolicy:
    """How one scene load treats missing and unreadable textures, and what it found.

    With ``mode="error"`` (the default) the first problem raises a
    :class:`~rendergraph.errors.SceneError` (:class:`~rendergraph.errors.SceneFileNotFoundError`
    when the file does not exist) whose message names the texture file and the material.
    With ``mode="flat"`` the texture is dropped (the material renders its flat colour) and
    :meth:`warn` issues **one** :class:`TextureFallbackWarning` listing every dropped texture.

    An OBJ's missing material library (``mtllib``) is reported here too (``kind="library"``):
    an error, or in ``flat`` mode its faces render with the default material, named in the
    same one warning.
    """

    def __init__(self, mode: str = "error") -> None:
        if mode not in MISSING_TEXTURE_MODES:
            raise ValueError(f"missing_textures must be one of {', '.join(MISSING_TEXTURE_MODES)}, got {mode!r}")
        self.mode = mode
        self.problems: list[str] = []
        self.libraries: list[str] = []

    def report(self, message: str, *, file: str | None, missing: bool, hint: str | None = None,
               where: str | None = None, kind: str = "texture") -> None:
        """Raise (mode ``error``) or remember (mode ``flat``) one unusable texture, or
        (``kind="library"``) one missing material library."""
        if self.mode == "error":
            cls = SceneFileNotFoundError if missing else SceneError
            fix = f"{hint}, or" if hint else "fix it, or"
            instead = "the flat colour" if kind == "texture" else "the default material"
            raise cls(message, file=file, hint=f'{fix} set "missing_textures": "flat" (a scene-file key, '
                                               "load_scene(..., missing_textures='flat'), or --missing-textures flat) "
                                               f"to render {instead} instead", where=where)
        (self.problems if kind == "texture" else self.libraries).append(f"{file}: {message}" if file else message)

    def usable(self, path: Path, *, srgb: bool, normal_map: bool, message: str, file: str | None,
               where: str | None = None) -> bool:
        """Decode ``path`` now (warming the memo for :func:`load_texture`); report it if that fails.

        ``message`` starts the report (it names the material); the decoder's reason follows.
        """
        try:
            load_texture(path, srgb=srgb, normal_map=normal_map)
        except SceneFileNotFoundError:
            self.report(f"{message}texture '{path.name}' not found (looked for {path})", file=file, missing=True,
                        where=where)
            return False
        except TextureDecodeError as exc:
            self.report(f"{message}cannot read texture '{path.name}' ({exc.reason})", file=file, missing=False,
                        hint="re-save the image as PNG or JPEG", where=where)
            return False
        return True

    def warn(self, stacklevel: int = 3) -> None:
        """Issue the one warning for everything :meth:`report` collected, if anything."""
        said = []
        if self.libraries:
            n = len(self.libraries)
            said.append(f"{n} material librar{'ies' if n != 1 else 'y'} could not be used; "
                        f"{'their' if n != 1 else 'its'} faces render with the default material: "
                        + "; ".join(self.libraries))
        if self.problems:
            n = len(self.problems)
            said.append(f"{n} texture{'s' if n != 1 else ''} could not be used; "
                        f"{'their materials render' if n != 1 else 'its material renders'} the flat colour: "
                        + "; ".join(self.problems))
        if said:
            warnings.warn(". ".join(said), TextureFallbackWarning, stacklevel=stacklevel)
        self.problems, self.libraries = [], []


# -- the textures of a scene's materials -------------------------------------------------------


@dataclass(frozen=True)
class MaterialTextures:
    """The decoded textures of a scene's materials (see :func:`material_textures`).

    Attributes:
        textures: the distinct textures, each once.
        base: ``(M,) int64`` index into ``textures`` of each material's base colour, -1 if none.
        normal: ``(M,) int64`` likewise for the normal map.
        normal_scale: ``(M,) float64``.
    """

    textures: tuple[Texture, ...]
    base: NDArray[np.int64]
    normal: NDArray[np.int64]
    normal_scale: NDArray[np.float64]


def _resolve_texture(m: Material, slot: str, value: Path | Texture, *, normal_map: bool) -> Texture:
    """A material's texture slot decoded: a :class:`Texture` as it is, a file through :func:`load_texture`."""
    if isinstance(value, Texture):
        return value
    try:
        return load_texture(value, srgb=not normal_map, normal_map=normal_map)
    except SceneFileNotFoundError:
        raise SceneFileNotFoundError(f"material '{m.name}': {slot} '{value}' not found", file=str(value),
                                     hint="restore the file, or reload the scene with missing_textures=\"flat\"") \
            from None
    except TextureDecodeError as exc:
        raise SceneError(f"material '{m.name}': cannot read {slot} '{value}' ({exc.reason})", file=str(value),
                         hint="re-save it as PNG or JPEG") from None


def material_textures(scene: Scene) -> MaterialTextures | None:
    """Every material's textures, decoded; ``None`` when no material has one.

    Texture files are decoded when this is called (through :func:`load_texture`, whose memo
    entry is checked against the file's version each time), so a file deleted or damaged after
    the scene was loaded is reported here, naming the material and the slot.

    Raises:
        SceneFileNotFoundError: a material's texture file is gone.
        SceneError: a material's texture file cannot be decoded.
    """
    if not any(m.has_textures for m in scene.materials):
        return None
    textures: list[Texture] = []
    index: dict[int, int] = {}  # id() of a texture in ``textures``, which keeps it alive meanwhile

    def add(tex: Texture) -> int:
        if id(tex) not in index:
            index[id(tex)] = len(textures)
            textures.append(tex)
        return index[id(tex)]

    base, normal = [], []
    for m in scene.materials:
        base.append(-1 if m.diffuse_texture is None else
                    add(_resolve_texture(m, "diffuse_texture", m.diffuse_texture, normal_map=False)))
        normal.append(-1 if m.normal_texture is None else
                      add(_resolve_texture(m, "normal_texture", m.normal_texture, normal_map=True)))
    return MaterialTextures(tuple(textures), np.array(base, dtype=np.int64), np.array(normal, dtype=np.int64),
                            np.array([m.normal_scale for m in scene.materials], dtype=np.float64))
