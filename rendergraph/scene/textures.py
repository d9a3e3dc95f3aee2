"""Textures: decoded images, box-filtered mip pyramids, trilinear sampling with wrap modes.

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
* **Addressing**: ``uv`` has its origin at the image's **bottom-left** (OBJ, and glTF after
  trimesh's flip); texel ``(row r, col c)`` of a ``h x w`` level has its centre at
  ``u = (c + 0.5) / w``, ``v = 1 - (r + 0.5) / h``.  Wrap modes per axis: ``"repeat"``,
  ``"clamp"`` (to the edge texel) and ``"mirror"`` (mirrored repeat), as glTF samplers.
* **Filtering**: bilinear within a level and linear between the two levels around the LOD
  (trilinear).  The LOD is OpenGL's isotropic ``log2(rho)`` with ``rho`` the longer of the
  pixel's two screen-axis footprints in texels, ``rho_x = |(du/dx * w, dv/dx * h)|``
  (:func:`texture_lod`), clamped to ``[0, levels - 1]``.  The uv derivatives are analytic per
  pixel (:func:`uv_footprint`): exact derivatives of the perspective-correct uv of the
  pixel's own triangle, so there is no finite-difference error and no bleeding across uv
  seams or silhouettes.

The sampling and footprint kernels are numba (rows split across threads); each has a plain
numpy reference here (:func:`sample_reference`, :func:`uv_footprint_reference`) that the tests
compare against exactly.
"""

from __future__ import annotations

import hashlib
import io
import re
import threading
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, TYPE_CHECKING

import numpy as np
from numba import njit, prange

from rendergraph.errors import SceneError, SceneFileNotFoundError
from rendergraph.imageio import srgb_to_linear

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "MISSING_TEXTURE_MODES",
    "WRAP_MODES",
    "TextureDecodeError",
    "TexturePolicy",
    "Texture",
    "TextureFallbackWarning",
    "build_mips",
    "decode_image",
    "height_to_normal_map",
    "load_texture",
    "sample",
    "sample_reference",
    "texture_lod",
    "uv_footprint",
    "uv_footprint_reference",
]

#: Wrap modes, in the order the kernels number them.
WRAP_MODES = ("repeat", "clamp", "mirror")
#: glTF sampler ``wrapS`` / ``wrapT`` codes.
GLTF_WRAP = {10497: "repeat", 33071: "clamp", 33648: "mirror"}


class TextureFallbackWarning(UserWarning):
    """Textures that could not be used were replaced by their material's flat colour.

    Issued once per scene load (``"missing_textures": "flat"``), listing every texture.
    """


# -- decoding --------------------------------------------------------------------------------


def _pil() -> Any:
    from PIL import Image

    return Image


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
    image_mod = _pil()
    try:
        with image_mod.open(io.BytesIO(data)) as img:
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
            read-only (:func:`build_mips`).
        wrap: ``(u, v)`` wrap modes, each one of :data:`WRAP_MODES`.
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
        frozen = []
        for lvl in levels:
            lvl = np.ascontiguousarray(lvl)
            if lvl.flags.writeable:
                lvl = lvl.copy()
                lvl.flags.writeable = False
            frozen.append(lvl)
        object.__setattr__(self, "levels", tuple(frozen))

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
        """Decode image bytes (PNG, JPEG, ... anything Pillow reads); see :func:`load_texture`."""
        return _texture_from_pixels(_open(data, name), srgb=srgb, normal_map=normal_map, wrap=_check_wrap(wrap),
                                    name=name, source_key=hashlib.sha256(data).hexdigest())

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

    @cached_property
    def _packed(self) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
        """All levels in one flat array, and ``(levels, 3)`` rows of (offset, height, width)."""
        table = np.zeros((self.n_levels, 3), dtype=np.int64)
        offset = 0
        for k, lvl in enumerate(self.levels):
            table[k] = (offset, lvl.shape[0], lvl.shape[1])
            offset += lvl.size
        data = np.concatenate([lvl.ravel() for lvl in self.levels]) if self.n_levels > 1 else self.levels[0].ravel()
        return np.ascontiguousarray(data, dtype=np.float32), table

    def wrap_codes(self) -> NDArray[np.int64]:
        return np.array([WRAP_MODES.index(w) for w in self.wrap], dtype=np.int64)

    def sample(self, uv: ArrayLike, lod: ArrayLike | float = 0.0) -> NDArray[np.float32]:
        """Trilinear samples at ``uv`` ``(..., 2)`` with level of detail ``lod`` (``(...)`` or a scalar).

        Returns ``(..., 3) float32``.  See :func:`sample` for the rules.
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


# A small cache of decoded textures, keyed on the file's identity and how it was decoded, so a
# scene loaded (and checked) once is not decoded again by every render in the same process.
_CACHE: OrderedDict[tuple[Any, ...], Texture] = OrderedDict()
_CACHE_LOCK = threading.Lock()
_CACHE_MAX_BYTES = 1 << 30


def load_texture(path: str | Path, *, srgb: bool, normal_map: bool = False,
                 wrap: str | tuple[str, str] = "repeat") -> Texture:
    """Decode an image file into a :class:`Texture` (cached per file version and decoding).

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
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size, bool(srgb) and not normal_map, bool(normal_map), wrap_pair)
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            _CACHE.move_to_end(key)
            return hit
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise TextureDecodeError(str(p), str(exc)) from None
    tex = _texture_from_pixels(_open(data, str(p)), srgb=srgb, normal_map=normal_map, wrap=wrap_pair, name=str(p),
                               source_key=hashlib.sha256(data).hexdigest())
    with _CACHE_LOCK:
        _CACHE[key] = tex
        total = sum(sum(lvl.nbytes for lvl in t.levels) for t in _CACHE.values())
        while total > _CACHE_MAX_BYTES and len(_CACHE) > 1:
            _, old = _CACHE.popitem(last=False)
            total -= sum(lvl.nbytes for lvl in old.levels)
    return tex


#: What a scene load does with a texture it cannot use: raise, or render the flat colour.
MISSING_TEXTURE_MODES = ("error", "flat")


class TexturePolicy:
    """How one scene load treats missing and unreadable textures, and what it found.

    With ``mode="error"`` (the default) the first problem raises a
    :class:`~rendergraph.errors.SceneError` (:class:`~rendergraph.errors.SceneFileNotFoundError`
    when the file does not exist) whose message names the texture file and the material.
    With ``mode="flat"`` the texture is dropped (the material renders its flat colour) and
    :meth:`warn` issues **one** :class:`TextureFallbackWarning` listing every dropped texture.
    """

    def __init__(self, mode: str = "error") -> None:
        if mode not in MISSING_TEXTURE_MODES:
            raise ValueError(f"missing_textures must be one of {', '.join(MISSING_TEXTURE_MODES)}, got {mode!r}")
        self.mode = mode
        self.problems: list[str] = []

    def report(self, message: str, *, file: str | None, missing: bool, hint: str | None = None,
               where: str | None = None) -> None:
        """Raise (mode ``error``) or remember (mode ``flat``) one unusable texture."""
        if self.mode == "error":
            cls = SceneFileNotFoundError if missing else SceneError
            fix = f"{hint}, or" if hint else "fix it, or"
            raise cls(message, file=file, hint=f'{fix} set "missing_textures": "flat" (a scene-file key, or '
                                               "load_scene(..., missing_textures='flat')) to render the flat colour "
                                               "instead", where=where)
        self.problems.append(f"{file}: {message}" if file else message)

    def usable(self, path: Path, *, srgb: bool, normal_map: bool, message: str, file: str | None,
               where: str | None = None) -> bool:
        """Decode ``path`` now (warming :func:`load_texture`'s cache); report it if that fails.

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
        if self.problems:
            import warnings

            n = len(self.problems)
            warnings.warn(f"{n} texture{'s' if n != 1 else ''} could not be used; "
                          f"{'their materials render' if n != 1 else 'its material renders'} the flat colour: "
                          + "; ".join(self.problems), TextureFallbackWarning, stacklevel=stacklevel)
            self.problems = []


# -- level of detail -------------------------------------------------------------------------


def texture_lod(duv: NDArray[np.float64], width: int, height: int) -> NDArray[np.float64]:
    """OpenGL's isotropic level of detail for a ``width x height`` texture.

    Args:
        duv: ``(H, W, 4)`` ``(du/dx, dv/dx, du/dy, dv/dy)`` per pixel (x right, y down).

    Returns:
        ``(H, W) float64`` ``log2(max(rho_x, rho_y))`` with ``rho_x = |(du/dx w, dv/dx h)|``,
        ``rho_y`` likewise; at least 0 (magnification uses level 0).  Zero footprints give 0.
    """
    d = np.asarray(duv, dtype=np.float64)
    rx = (d[..., 0] * width) ** 2 + (d[..., 1] * height) ** 2
    ry = (d[..., 2] * width) ** 2 + (d[..., 3] * height) ** 2
    rho2 = np.maximum(np.maximum(rx, ry), 1.0)  # rho < 1 is magnification: level 0
    return np.minimum(0.5 * np.log2(rho2), 1e6)


# -- sampling --------------------------------------------------------------------------------


@njit(cache=True)
def _wrap_index(i, n, mode):  # pragma: no cover - compiled
    if mode == 0:  # repeat
        return i % n  # numba follows Python: the result has the sign of n
    if mode == 1:  # clamp to edge
        return min(max(i, 0), n - 1)
    p = i % (2 * n)  # mirrored repeat: period 2n, second half reversed
    return p if p < n else 2 * n - 1 - p


@njit(cache=True)
def _bilinear_add(data, table, level, u, v, wrap_u, wrap_v, weight, acc):  # pragma: no cover - compiled
    """Bilinear sample of ``level`` at (u, v), all three channels; ``acc = acc + weight (s - acc)``."""
    off, h, w = table[level, 0], table[level, 1], table[level, 2]
    # Texel centres at (c + 0.5) / w; v runs up the image, rows down it.  Clamping the
    # coordinate keeps int64 conversion defined for absurd uv without changing any real sample.
    x = min(max(u * w - 0.5, -1e15), 1e15)
    y = min(max((1.0 - v) * h - 0.5, -1e15), 1e15)
    x0f = np.floor(x)
    y0f = np.floor(y)
    fx = x - x0f
    fy = y - y0f
    x0 = np.int64(x0f)
    y0 = np.int64(y0f)
    c0 = _wrap_index(x0, w, wrap_u)
    c1 = _wrap_index(x0 + 1, w, wrap_u)
    r0 = _wrap_index(y0, h, wrap_v)
    r1 = _wrap_index(y0 + 1, h, wrap_v)
    i00 = off + (r0 * w + c0) * 3
    i01 = off + (r0 * w + c1) * 3
    i10 = off + (r1 * w + c0) * 3
    i11 = off + (r1 * w + c1) * 3
    for k in range(3):
        a = np.float64(data[i00 + k])
        b = np.float64(data[i01 + k])
        c = np.float64(data[i10 + k])
        d = np.float64(data[i11 + k])
        # a + t (b - a): exact for equal endpoints, so a constant texture samples as that constant.
        top = a + fx * (b - a)
        bottom = c + fx * (d - c)
        s = top + fy * (bottom - top)
        if weight == 1.0:
            acc[k] = s
        else:
            acc[k] = acc[k] + weight * (s - acc[k])


@njit(cache=True, parallel=True)
def _sample_kernel(uv, lod, duv, from_duv, select, which, data, table, wrap, out):  # pragma: no cover - compiled
    h, w = uv.shape[0], uv.shape[1]
    n_levels = table.shape[0]
    tw, th = np.float64(table[0, 2]), np.float64(table[0, 1])
    for i in prange(h):
        acc = np.zeros(3)
        for j in range(w):
            if select.shape[0] > 0 and select[i, j] != which:
                continue
            u, v = uv[i, j, 0], uv[i, j, 1]
            if from_duv:  # texture_lod, per pixel
                ax, ay = duv[i, j, 0] * tw, duv[i, j, 1] * th
                bx, by = duv[i, j, 2] * tw, duv[i, j, 3] * th
                rho2 = max(max(ax * ax + ay * ay, bx * bx + by * by), 1.0)
                lam = min(0.5 * np.log2(rho2), 1e6)
            else:
                lam = lod[i, j]
            lam = min(max(lam, 0.0), n_levels - 1.0)
            l0 = np.int64(np.floor(lam))
            f = lam - l0
            _bilinear_add(data, table, l0, u, v, wrap[0], wrap[1], 1.0, acc)
            if f > 0.0:
                _bilinear_add(data, table, l0 + 1, u, v, wrap[0], wrap[1], f, acc)
            for k in range(3):
                out[i, j, k] = acc[k]


def sample(texture: Texture, uv: ArrayLike, lod: ArrayLike | None = None, *, duv: ArrayLike | None = None,
           select: NDArray | None = None, which: int = 0, out: NDArray[np.float32] | None = None
           ) -> NDArray[np.float32]:
    """Trilinear, wrapped samples of ``texture`` (numba, rows split across threads).

    Args:
        texture: what to sample.
        uv: ``(H, W, 2)`` texture coordinates, bottom-left origin (float64 is used).
        lod: ``(H, W)`` level of detail (:func:`texture_lod`); clamped to ``[0, levels - 1]``.
        duv: instead of ``lod``, the ``(H, W, 4)`` uv derivatives (:func:`uv_footprint`); the
            kernel then evaluates :func:`texture_lod` per sampled pixel.
        select: optional ``(H, W)`` integer map; only pixels where ``select == which`` are
            sampled, the rest of ``out`` is left as it was.
        out: ``(H, W, 3) float32`` to write into; a new zero buffer by default.

    Returns:
        ``out``: per channel, bilinear at ``floor(lod)`` blended linearly with bilinear at
        ``floor(lod) + 1`` by the fractional part, computed in float64.
    """
    uv_a = np.ascontiguousarray(uv, dtype=np.float64)
    if uv_a.ndim != 3 or uv_a.shape[2] != 2:
        raise ValueError(f"uv must be (H, W, 2), got {uv_a.shape}")
    h, w = uv_a.shape[:2]
    if (lod is None) == (duv is None):
        raise ValueError("give exactly one of lod and duv")
    lod_a = np.zeros((1, 1)) if lod is None else np.ascontiguousarray(lod, dtype=np.float64)
    duv_a = np.zeros((1, 1, 4)) if duv is None else np.ascontiguousarray(duv, dtype=np.float64)
    if (lod is not None and lod_a.shape != (h, w)) or (duv is not None and duv_a.shape != (h, w, 4)):
        raise ValueError(f"lod must be (H, W) and duv (H, W, 4) for uv {uv_a.shape}")
    if out is None:
        out = np.zeros((h, w, 3), dtype=np.float32)
    sel = np.zeros((0, 0), dtype=np.int32) if select is None else np.ascontiguousarray(select, dtype=np.int32)
    data, table = texture._packed
    _sample_kernel(uv_a, lod_a, duv_a, duv is not None, sel, int(which), data, table, texture.wrap_codes(), out)
    return out


def _wrap_reference(i: NDArray[np.int64], n: int, mode: str) -> NDArray[np.int64]:
    if mode == "repeat":
        return np.mod(i, n)
    if mode == "clamp":
        return np.clip(i, 0, n - 1)
    p = np.mod(i, 2 * n)
    return np.where(p < n, p, 2 * n - 1 - p)


def _bilinear_reference(level: NDArray[np.float32], u: NDArray[np.float64], v: NDArray[np.float64],
                        wrap: tuple[str, str]) -> NDArray[np.float64]:
    h, w = level.shape[:2]
    x = np.clip(u * w - 0.5, -1e15, 1e15)
    y = np.clip((1.0 - v) * h - 0.5, -1e15, 1e15)
    x0f, y0f = np.floor(x), np.floor(y)
    fx, fy = (x - x0f)[..., None], (y - y0f)[..., None]
    x0, y0 = x0f.astype(np.int64), y0f.astype(np.int64)
    c0, c1 = _wrap_reference(x0, w, wrap[0]), _wrap_reference(x0 + 1, w, wrap[0])
    r0, r1 = _wrap_reference(y0, h, wrap[1]), _wrap_reference(y0 + 1, h, wrap[1])
    lv = level.astype(np.float64)
    a, b, c, d = lv[r0, c0], lv[r0, c1], lv[r1, c0], lv[r1, c1]
    top = a + fx * (b - a)
    bottom = c + fx * (d - c)
    return top + fy * (bottom - top)


def sample_reference(texture: Texture, uv: ArrayLike, lod: ArrayLike) -> NDArray[np.float32]:
    """Plain numpy formulation of :func:`sample` (every pixel), the reference it is tested against."""
    uv_a = np.asarray(uv, dtype=np.float64)
    lam = np.clip(np.asarray(lod, dtype=np.float64), 0.0, texture.n_levels - 1.0)
    l0 = np.floor(lam).astype(np.int64)
    f = (lam - l0)[..., None]
    out = np.zeros(uv_a.shape[:-1] + (3,))
    for level in np.unique(l0):
        m = l0 == level
        u, v = uv_a[m][:, 0], uv_a[m][:, 1]
        s = _bilinear_reference(texture.levels[level], u, v, texture.wrap)
        if level + 1 < texture.n_levels:
            fm = f[m]
            s1 = _bilinear_reference(texture.levels[level + 1], u, v, texture.wrap)
            s = np.where(fm > 0.0, s + fm * (s1 - s), s)
        out[m] = s
    return out.astype(np.float32)


# -- analytic uv derivatives -----------------------------------------------------------------


@njit(cache=True, parallel=True)
def _footprint_kernel(face_id, bary, faces, uv, clip, face_select, sx, sy, out_uv, out_d):  # pragma: no cover
    h, w = face_id.shape
    for i in prange(h):
        for j in range(w):
            f = face_id[i, j]
            if f < 0 or not face_select[f]:
                for k in range(2):
                    out_uv[i, j, k] = 0.0
                for k in range(4):
                    out_d[i, j, k] = 0.0
                continue
            a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
            b0, b1, b2 = np.float64(bary[i, j, 0]), np.float64(bary[i, j, 1]), np.float64(bary[i, j, 2])
            u = b0 * uv[a, 0] + b1 * uv[b, 0] + b2 * uv[c, 0]
            v = b0 * uv[a, 1] + b1 * uv[b, 1] + b2 * uv[c, 1]
            out_uv[i, j, 0] = u
            out_uv[i, j, 1] = v
            # Rows of M = [X; Y; W] (columns are the corners' clip x, y, w).  M^-1 has columns
            # (Y x W, W x X, X x Y) / det; its first two give d(bary / w)/d(ndc x, ndc y).
            x0, x1, x2 = clip[a, 0], clip[b, 0], clip[c, 0]
            y0, y1, y2 = clip[a, 1], clip[b, 1], clip[c, 1]
            w0, w1, w2 = clip[a, 3], clip[b, 3], clip[c, 3]
            gx0, gx1, gx2 = y1 * w2 - y2 * w1, y2 * w0 - y0 * w2, y0 * w1 - y1 * w0  # Y x W
            gy0, gy1, gy2 = w1 * x2 - w2 * x1, w2 * x0 - w0 * x2, w0 * x1 - w1 * x0  # W x X
            det = x0 * gx0 + x1 * gx1 + x2 * gx2
            wp = b0 * w0 + b1 * w1 + b2 * w2  # the pixel's clip w (perspective-correct)
            if det == 0.0 or not np.isfinite(det):
                for k in range(4):
                    out_d[i, j, k] = 0.0
                continue
            s = wp / det
            # du/dndc = w * sum_k g_k (u_k - u); then ndc -> pixels (y down).
            dudx = s * (gx0 * (uv[a, 0] - u) + gx1 * (uv[b, 0] - u) + gx2 * (uv[c, 0] - u)) * sx
            dvdx = s * (gx0 * (uv[a, 1] - v) + gx1 * (uv[b, 1] - v) + gx2 * (uv[c, 1] - v)) * sx
            dudy = s * (gy0 * (uv[a, 0] - u) + gy1 * (uv[b, 0] - u) + gy2 * (uv[c, 0] - u)) * sy
            dvdy = s * (gy0 * (uv[a, 1] - v) + gy1 * (uv[b, 1] - v) + gy2 * (uv[c, 1] - v)) * sy
            if not (np.isfinite(dudx) and np.isfinite(dvdx) and np.isfinite(dudy) and np.isfinite(dvdy)):
                dudx, dvdx, dudy, dvdy = 0.0, 0.0, 0.0, 0.0
            out_d[i, j, 0] = dudx
            out_d[i, j, 1] = dvdx
            out_d[i, j, 2] = dudy
            out_d[i, j, 3] = dvdy


def uv_footprint(face_id: NDArray, bary: NDArray, faces: NDArray, uv: ArrayLike, clip: ArrayLike, width: int,
                 height: int, *, face_select: NDArray | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-pixel uv and its exact screen-space derivatives.

    Args:
        face_id, bary: the rasterizer's ``(H, W)`` and ``(H, W, 3)`` result.
        faces: ``(F, 3)`` the rasterized faces.
        uv: ``(V, 2)`` per-vertex texture coordinates.
        clip: ``(V, 4)`` the clip-space positions that were rasterized.
        width, height: the image size (NDC to pixel scale).
        face_select: ``(F,) bool``; pixels of other faces get zeros.  Default: all faces.

    Returns:
        ``(uv, duv)``: ``(H, W, 2) float64`` perspective-correct uv and ``(H, W, 4) float64``
        ``(du/dx, dv/dx, du/dy, dv/dy)`` in uv units per pixel, x right and y down; zeros
        where empty or unselected.

    The derivatives are those of the triangle's own rational uv(x, y) (homogeneous
    rasterization, Olano and Greer 1997): with ``M`` the 3x3 matrix of the corners' clip
    ``(x, y, w)`` as columns, ``bary / w = M^-1 (x_ndc, y_ndc, 1)``, so
    ``du/dx_ndc = w * sum_k (M^-1)[k, 0] (u_k - u)``; valid also for triangles clipped by the
    near plane.  Triangles whose plane passes through the eye (``det M = 0``) get zeros.
    """
    fid = np.ascontiguousarray(face_id, dtype=np.int32)
    h, w = fid.shape
    f = np.ascontiguousarray(faces, dtype=np.int64)
    sel = np.ones(len(f), dtype=np.bool_) if face_select is None else np.ascontiguousarray(face_select, dtype=np.bool_)
    out_uv = np.empty((h, w, 2))
    out_d = np.empty((h, w, 4))
    _footprint_kernel(fid, np.ascontiguousarray(bary, dtype=np.float32), f, np.ascontiguousarray(uv, dtype=np.float64),
                      np.ascontiguousarray(clip, dtype=np.float64), sel, 2.0 / width, -2.0 / height, out_uv, out_d)
    return out_uv, out_d


def uv_footprint_reference(face_id: NDArray, bary: NDArray, faces: NDArray, uv: ArrayLike, clip: ArrayLike,
                           width: int, height: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """numpy formulation of :func:`uv_footprint` (all faces selected), by explicit matrix inverse."""
    fid = np.asarray(face_id)
    h, w = fid.shape
    out_uv, out_d = np.zeros((h, w, 2)), np.zeros((h, w, 4))
    covered = fid >= 0
    corners = np.asarray(faces)[fid[covered]]  # (n, 3)
    b = np.asarray(bary, dtype=np.float64)[covered]  # (n, 3)
    uvc = np.asarray(uv, dtype=np.float64)[corners]  # (n, 3, 2)
    c = np.asarray(clip, dtype=np.float64)[corners]  # (n, 3, 4)
    m = np.stack([c[..., 0], c[..., 1], c[..., 3]], axis=1)  # rows X, Y, W; columns corners
    g = np.linalg.inv(m)  # (n, 3, 3); g[:, k, 0] = d(b_k / w)/dx_ndc
    p_uv = np.einsum("nk,nkc->nc", b, uvc)
    wp = np.einsum("nk,nk->n", b, c[..., 3])
    diff = uvc - p_uv[:, None, :]  # (n, 3, 2)
    ddx = wp[:, None] * np.einsum("nk,nkc->nc", g[:, :, 0], diff) * (2.0 / width)
    ddy = wp[:, None] * np.einsum("nk,nkc->nc", g[:, :, 1], diff) * (-2.0 / height)
    out_uv[covered] = p_uv
    out_d[covered] = np.concatenate([ddx, ddy], axis=1)
    return out_uv, out_d


# -- normal mapping --------------------------------------------------------------------------


@njit(cache=True, parallel=True)
def _frame_kernel(face_id, bary, faces, corner_t, positions, normal, nmap, face_nmap, face_scale, two_sided,
                  do_normal, do_tangent, out_n, out_t):  # pragma: no cover - compiled
    h, w = face_id.shape
    for i in prange(h):
        for j in range(w):
            f = face_id[i, j]
            if f < 0:
                if do_normal:
                    for k in range(3):
                        out_n[i, j, k] = 0.0
                if do_tangent:
                    for k in range(4):
                        out_t[i, j, k] = 0.0
                continue
            a, b, d = faces[f, 0], faces[f, 1], faces[f, 2]
            b0, b1, b2 = np.float64(bary[i, j, 0]), np.float64(bary[i, j, 1]), np.float64(bary[i, j, 2])
            nx, ny, nz = np.float64(normal[i, j, 0]), np.float64(normal[i, j, 1]), np.float64(normal[i, j, 2])
            tx = b0 * corner_t[f, 0, 0] + b1 * corner_t[f, 1, 0] + b2 * corner_t[f, 2, 0]
            ty = b0 * corner_t[f, 0, 1] + b1 * corner_t[f, 1, 1] + b2 * corner_t[f, 2, 1]
            tz = b0 * corner_t[f, 0, 2] + b1 * corner_t[f, 1, 2] + b2 * corner_t[f, 2, 2]
            tw = b0 * corner_t[f, 0, 3] + b1 * corner_t[f, 1, 3] + b2 * corner_t[f, 2, 3]
            s = 1.0 if tw >= 0.0 else -1.0
            if two_sided:
                # The same test as the G-buffer's shading normals: a visible back face was
                # shaded as its front, so its whole frame turns round (T and B with N).
                px = b0 * positions[a, 0] + b1 * positions[b, 0] + b2 * positions[d, 0]
                py = b0 * positions[a, 1] + b1 * positions[b, 1] + b2 * positions[d, 1]
                pz = b0 * positions[a, 2] + b1 * positions[b, 2] + b2 * positions[d, 2]
                e1x = positions[b, 0] - positions[a, 0]
                e1y = positions[b, 1] - positions[a, 1]
                e1z = positions[b, 2] - positions[a, 2]
                e2x = positions[d, 0] - positions[a, 0]
                e2y = positions[d, 1] - positions[a, 1]
                e2z = positions[d, 2] - positions[a, 2]
                gx = e1y * e2z - e1z * e2y
                gy = e1z * e2x - e1x * e2z
                gz = e1x * e2y - e1y * e2x
                gl = np.sqrt(gx * gx + gy * gy + gz * gz)
                if gl > 0.0:
                    gx /= gl
                    gy /= gl
                    gz /= gl
                if (gx * -px + gy * -py + gz * -pz) < 0.0:
                    tx, ty, tz, s = -tx, -ty, -tz, -s
            # Gram-Schmidt against the shading normal.
            dot = nx * tx + ny * ty + nz * tz
            tx, ty, tz = tx - dot * nx, ty - dot * ny, tz - dot * nz
            tl = np.sqrt(tx * tx + ty * ty + tz * tz)
            if tl > 1e-12:
                tx, ty, tz = tx / tl, ty / tl, tz / tl
            else:  # no usable tangent: any unit perpendicular (Duff et al. 2017)
                sg = 1.0 if nz >= 0.0 else -1.0
                aa = -1.0 / (sg + nz)
                bb = nx * ny * aa
                tx, ty, tz = 1.0 + sg * nx * nx * aa, sg * bb, -sg * nx
                s = 1.0
            if do_tangent:
                out_t[i, j, 0] = tx
                out_t[i, j, 1] = ty
                out_t[i, j, 2] = tz
                out_t[i, j, 3] = s
            if not do_normal:
                continue
            if face_nmap[f]:
                mx = 2.0 * np.float64(nmap[i, j, 0]) - 1.0
                my = 2.0 * np.float64(nmap[i, j, 1]) - 1.0
                mz = 2.0 * np.float64(nmap[i, j, 2]) - 1.0
                mx *= face_scale[f]
                my *= face_scale[f]
                ml = np.sqrt(mx * mx + my * my + mz * mz)
                if ml > 0.0:
                    mx, my, mz = mx / ml, my / ml, mz / ml
                else:
                    mx, my, mz = 0.0, 0.0, 1.0
                bx = s * (ny * tz - nz * ty)
                by = s * (nz * tx - nx * tz)
                bz = s * (nx * ty - ny * tx)
                rx = tx * mx + bx * my + nx * mz
                ry = ty * mx + by * my + ny * mz
                rz = tz * mx + bz * my + nz * mz
                rl = np.sqrt(rx * rx + ry * ry + rz * rz)
                if rl > 0.0:
                    nx, ny, nz = rx / rl, ry / rl, rz / rl
            out_n[i, j, 0] = nx
            out_n[i, j, 1] = ny
            out_n[i, j, 2] = nz


def tangent_frames(face_id: NDArray, bary: NDArray, faces: NDArray, corner_tangents: ArrayLike,
                   positions: ArrayLike, normal: NDArray[np.float32], *, normal_map: NDArray[np.float32] | None = None,
                   face_normal_map: ArrayLike | None = None, face_scale: ArrayLike | None = None,
                   two_sided: bool = True, outputs: tuple[str, ...] = ("normal", "tangent")
                   ) -> dict[str, NDArray[np.float32]]:
    """Per-pixel tangent frames and normal-mapped normals (numba, rows split across threads).

    Args:
        face_id, bary: the rasterizer's ``(H, W)`` and ``(H, W, 3)`` result.
        faces: ``(F, 3)`` vertex indices.
        corner_tangents: ``(F, 3, 4)`` per-corner tangent (xyz in the output space) and
            handedness (:attr:`~rendergraph.scene.geometry.SceneGeometry.corner_tangents`).
        positions: ``(V, 3)`` vertex positions in the output space, eye at the origin (for the
            two-sided test).
        normal: ``(H, W, 3) float32`` unit shading normals, already turned toward the eye on
            visible back faces when ``two_sided``.
        normal_map: ``(H, W, 3) float32`` sampled normal-map texels (``0.5 + 0.5 n``, linear).
        face_normal_map: ``(F,) bool``, which faces are normal mapped.
        face_scale: ``(F,) float64`` ``normal_scale`` per face.
        outputs: any of ``"normal"``, ``"tangent"``.

    Returns:
        ``"normal"``: ``(H, W, 3) float32``: ``normalize(T m_x + B m_y + N m_z)`` with
        ``m = normalize((2 t - 1) * (scale, scale, 1))``, ``B = w cross(N, T)``, where the face
        is normal mapped; ``N`` elsewhere.  ``"tangent"``: ``(H, W, 4) float32``, the unit
        tangent Gram-Schmidt orthogonalized against ``N`` (unperturbed) and the handedness
        w = +-1; where the interpolated tangent vanishes, a fixed perpendicular with w = 1.
        Both 0 where empty.  On a visible back face (``two_sided``) T and w are negated with N,
        so the whole frame turns round and the normal map keeps its sense.
    """
    fid = np.ascontiguousarray(face_id, dtype=np.int32)
    h, w = fid.shape
    n_faces = len(faces)
    do_n, do_t = "normal" in outputs, "tangent" in outputs
    out_n = np.empty((h, w, 3), dtype=np.float32) if do_n else np.zeros((1, 1, 3), dtype=np.float32)
    out_t = np.empty((h, w, 4), dtype=np.float32) if do_t else np.zeros((1, 1, 4), dtype=np.float32)
    nmap = np.zeros((1, 1, 3), dtype=np.float32) if normal_map is None else np.ascontiguousarray(normal_map,
                                                                                                 np.float32)
    fmap = np.zeros(n_faces, dtype=np.bool_) if face_normal_map is None or normal_map is None else \
        np.ascontiguousarray(face_normal_map, dtype=np.bool_)
    fscale = np.ones(n_faces) if face_scale is None else np.ascontiguousarray(face_scale, dtype=np.float64)
    _frame_kernel(fid, np.ascontiguousarray(bary, dtype=np.float32), np.ascontiguousarray(faces, dtype=np.int64),
                  np.ascontiguousarray(corner_tangents, dtype=np.float64), np.ascontiguousarray(positions, np.float64),
                  np.ascontiguousarray(normal, dtype=np.float32), nmap, fmap, fscale, bool(two_sided), do_n, do_t,
                  out_n, out_t)
    out = {}
    if do_n:
        out["normal"] = out_n
    if do_t:
        out["tangent"] = out_t
    return out


def perturb_normals_reference(normal: NDArray, tangent: NDArray, texel: NDArray, scale: ArrayLike) -> NDArray:
    """numpy formulation of the normal-map step of :func:`tangent_frames`.

    Args:
        normal: ``(..., 3)`` unit normals N; tangent: ``(..., 4)`` unit T (perpendicular to N)
        and w; texel: ``(..., 3)`` normal-map values; scale: ``(...)`` or a scalar.

    Returns:
        ``(..., 3) float64`` perturbed unit normals.
    """
    n = np.asarray(normal, dtype=np.float64)
    t = np.asarray(tangent, dtype=np.float64)
    m = 2.0 * np.asarray(texel, dtype=np.float64) - 1.0
    sc = np.asarray(scale, dtype=np.float64)[..., None]
    m = np.concatenate([m[..., :2] * sc, m[..., 2:]], axis=-1)
    ml = np.linalg.norm(m, axis=-1, keepdims=True)
    m = np.where(ml > 0, m / np.where(ml > 0, ml, 1.0), np.array([0.0, 0.0, 1.0]))
    b = t[..., 3:4] * np.cross(n, t[..., :3])
    r = t[..., :3] * m[..., 0:1] + b * m[..., 1:2] + n * m[..., 2:3]
    rl = np.linalg.norm(r, axis=-1, keepdims=True)
    return np.where(rl > 0, r / np.where(rl > 0, rl, 1.0), n)
