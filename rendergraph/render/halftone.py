"""``halftone``: a G-buffer printed as dots on a rotated screen, larger where it is darker.

Seed report section 6.3: each pixel finds its cell on a coarse grid of dots and is inked
when it lies within the dot, whose radius grows as the pixel's total (Phong) lighting
falls; inked pixels take a quantized colour, the rest the paper colour.  The seed found
that quantizing ``N.L`` before summing the lighting gave wrong results and quantized the
*final* lighting value instead; this pass does the same.  Per covered pixel::

    I      = lum(ambient) * ao + sum_k lum(radiance_k) * atten_k * visibility_k * max(N.L_k, 0)
    tone   = clip(I / white, 0, 1)            lighting value; 1 = paper (no dot)
    d      = 1 - tone                         darkness = the dot's share of the cell
    ink    = albedo * shades[band(tone)]      band() as in ``toon``: an edge goes up
    colour = paper + coverage(d, x, y) * (ink - paper)

``lum`` is Rec. 709 luminance of a light's linear RGB (:data:`rendergraph.render.lighting.LUMINANCE`):
the lighting value is the ambient + diffuse part of the Phong model for a white surface
(the stylized passes get no specular inputs), the surface colour enters only as the ink.

**The screen.**  Cells are ``cell`` pixels square, rotated ``angle`` degrees
counter-clockwise as displayed, with a lattice point at the image's top-left corner.  For
pixel centre ``p = (j + 0.5, i + 0.5)`` (y down), ``u = (x cos a - y sin a) / cell`` and
``v = (x sin a + y cos a) / cell`` are cell coordinates and ``rho = cell * |(frac(u) - 1/2,
frac(v) - 1/2)|`` is the distance in pixels to the nearest dot centre.  (The nearest
centre is always the pixel's own cell's: the square cells are the lattice's Voronoi cells,
so where dots overlap their borders the union of the dots is still ``rho <= r``.)

**Area-correct radius.**  ``F(r)`` is the fraction of a cell within ``r`` of its centre::

    F(r) = pi r^2 / cell^2                                          r <= cell/2
    F(r) = (pi r^2 - 4 (r^2 acos(h/r) - h sqrt(r^2 - h^2))) / cell^2 cell/2 <= r <= cell/sqrt2, h = cell/2
    F(r) = 1                                                        r >= cell/sqrt2

(beyond ``cell/2`` the disc is clipped by the four cell sides, i.e. neighbouring dots
merge).  Without antialiasing, a pixel is inked when ``rho < r`` with ``r = F^-1(d)``: the
closed form ``r = cell sqrt(d / pi)`` up to ``d = pi/4`` and the numerical inverse of the
clipped-disc area above it, reaching ``cell / sqrt 2`` (the whole cell) at ``d = 1``.

With ``antialias`` the pixel's coverage is a 1-pixel linear ramp on the signed distance,
``clip(r - rho + 1/2, 0, 1)``.  The ramp adds area (about ``pi/12`` px^2 per dot, plus the
clipped corners), so the radius is instead solved from ``mean(clip(r - rho + 1/2, 0, 1)) =
d`` over the screen's own pixel-centre distances ``rho`` (a 256 x 256-pixel patch, or a
whole number of cells for integer cells): a flat region of darkness ``d`` is then covered
``d`` on average (measured on 128 x 128-pixel regions: within 1% for cells of 1 to 16
pixels at any angle; ``python benchmarks/stylized.py --accuracy``).  For a rotated screen
this is the continuous solution of ``integral_{r-1/2}^{r+1/2} F = d`` (``r^2 ~ F^-1(d)^2 -
1/12`` for mid tones); for an axis-aligned screen with an integer cell it accounts for each
cell being sampled at the same ``cell^2`` points (the continuous solution would bias the
tone by up to 2.3% at 8 pixels); for a
1-pixel cell at angle 0 it gives every pixel exactly coverage ``d``.  ``d = 0`` is never
inked and ``d = 1`` is always fully inked.

:func:`halftone_reference` is the float64 numpy reference; :func:`halftone` runs the fused
parallel numba kernel tested against it, :func:`rendergraph.render.lighting.halftone_kernel`
(it lives beside the per-light helper it inlines; the screen and radius tables stay here).
"""

from __future__ import annotations

import math

import numpy as np

from .lighting import (
    LUMINANCE,
    PackedLights,
    direct_terms_reference,
    halftone_kernel,
    pack_lights,
)
from .parallel import for_blocks
from .toon import (
    DEFAULT_SHADES,
    DEFAULT_THRESHOLDS,
    band_index,
    check_bands,
    check_sizes,
)
from ..memo import MEMO
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..scene.model import Light
    from collections.abc import Sequence

#: Entries of the darkness -> radius table (darkness ``k / (N - 1)``).  Linear interpolation
#: between them moves a hard dot's area by at most ``1 / (4 (N - 1))`` = 6.1e-5 of a cell, at
#: the smallest dots where ``r ~ sqrt(d)`` bends most (measured: 1.2e-8 for d in [0.3, 0.7],
#: 3.4e-6 for d in [0.8, 1) where the dots merge).
RADIUS_TABLE_SIZE = 4097

#: Side in pixels of the patch of pixel centres whose distances calibrate the antialiased
#: radius (rounded up to whole cells for integer cell sizes, at least two cells across).
CALIBRATION_PATCH = 256

_SQRT_HALF = math.sqrt(0.5)


# -- the screen ------------------------------------------------------------------------------

def screen_axes(cell: float, angle: float) -> tuple[float, float]:
    """``(cos(angle) / cell, sin(angle) / cell)``: the pixel -> cell-coordinate factors."""
    t = math.radians(angle)
    return math.cos(t) / cell, math.sin(t) / cell


def screen_distance(height: int, width: int, cell: float, angle: float, *, row0: int = 0,
                    col0: int = 0) -> np.ndarray:
    """Distance in pixels from each pixel centre to the nearest dot centre of the screen.

    Args:
        height, width: size of the block of pixels.
        cell: cell side in pixels, > 0.
        angle: screen rotation in degrees, counter-clockwise as displayed.
        row0, col0: image coordinates of the block's top-left pixel.

    Returns:
        ``(height, width) float64`` in ``[0, cell / sqrt 2]``.
    """
    ca, sa = screen_axes(cell, angle)
    y = np.arange(row0, row0 + height, dtype=np.float64)[:, None] + 0.5
    x = np.arange(col0, col0 + width, dtype=np.float64)[None, :] + 0.5
    u = x * ca - y * sa
    v = x * sa + y * ca
    fu = u - np.floor(u) - 0.5
    fv = v - np.floor(v) - 0.5
    return cell * np.sqrt(fu * fu + fv * fv)


def cell_area_fraction(r: np.ndarray, cell: float) -> np.ndarray:
    """``F(r)``: fraction of a ``cell`` x ``cell`` square within ``r`` pixels of its centre."""
    x = np.asarray(r, dtype=np.float64) / cell
    out = np.where(x >= _SQRT_HALF, 1.0, np.pi * x * x)
    mid = (x > 0.5) & (x < _SQRT_HALF)
    xm = x[mid]
    out[mid] = np.pi * xm * xm - 4.0 * (xm * xm * np.arccos(0.5 / xm) - 0.5 * np.sqrt(xm * xm - 0.25))
    return np.where(x <= 0.0, 0.0, out)


@MEMO.memoize("halftone_radius")
def dot_radius_table(cell: float, angle: float, antialias: bool) -> np.ndarray:
    """Dot radius in pixels for darkness ``k / (N - 1)``, ``N =`` :data:`RADIUS_TABLE_SIZE`.

    Without ``antialias``: ``F^-1(d)`` (see the module docstring), from 0 to
    ``cell / sqrt 2``; independent of ``angle``.  With it: the radius whose 1-pixel ramp
    covers, on average over the screen's pixel centres, the fraction ``d``; from -1/2 to
    ``cell / sqrt 2 + 1/2``.

    Returns:
        ``(N,) float64``, non-decreasing, read-only (kept in the process memo per arguments).
    """
    d = np.linspace(0.0, 1.0, RADIUS_TABLE_SIZE)
    if not antialias:
        r_grid = np.linspace(0.0, cell * _SQRT_HALF, 1 << 16)
        radii = np.interp(d, cell_area_fraction(r_grid, cell), r_grid)
        inner = d <= np.pi / 4.0
        radii[inner] = cell * np.sqrt(d[inner] / np.pi)  # exact where the disc is inside the cell
    else:
        # Whole cells for integer cells (exact for axis-aligned screens); otherwise at least
        # two cells across so every part of a cell is sampled.
        if float(cell).is_integer() and cell <= CALIBRATION_PATCH:
            side = int(cell) * math.ceil(CALIBRATION_PATCH / cell)
        else:
            side = max(CALIBRATION_PATCH, math.ceil(2.0 * cell))
        rho = np.sort(screen_distance(side, side, cell, angle).ravel())
        prefix = np.concatenate([[0.0], np.cumsum(rho)])
        r_grid = np.linspace(-0.5, cell * _SQRT_HALF + 0.5, 1 << 14)
        lo, hi = r_grid - 0.5, r_grid + 0.5
        full = np.searchsorted(rho, lo, side="right")  # rho <= r - 1/2: coverage 1
        ramp = np.searchsorted(rho, hi, side="left")  # rho < r + 1/2: coverage r + 1/2 - rho
        mean = (full + hi * (ramp - full) - (prefix[ramp] - prefix[full])) / rho.size
        # mean is non-decreasing in r; where it is flat any radius gives the same mean, so
        # take the smallest.
        mean_u, first = np.unique(mean, return_index=True)
        radii = np.interp(d, mean_u, r_grid[first])
    radii.flags.writeable = False
    return radii


def dot_radius(darkness: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Linear interpolation in a :func:`dot_radius_table` (darkness in [0, 1])."""
    x = np.asarray(darkness, dtype=np.float64) * (table.shape[0] - 1)
    k = np.minimum(np.floor(x).astype(np.int64), table.shape[0] - 2)
    return table[k] + (x - k) * (table[k + 1] - table[k])


def dot_coverage_reference(darkness: np.ndarray, cell: float, angle: float, antialias: bool, *,
                           origin: tuple[int, int] = (0, 0)) -> np.ndarray:
    """Ink coverage in [0, 1] of each pixel for a per-pixel darkness (numpy, float64).

    Args:
        darkness: ``(H, W)`` in [0, 1]; 0 = no dot, 1 = the whole cell.
        cell, angle, antialias: the screen (see the module docstring).
        origin: ``(x0, y0)``, the image coordinates of the buffer's top-left pixel (a screen
            tile's): the dots stay where they are in the whole image.

    Returns:
        ``(H, W) float64``: 0 or 1 without ``antialias``, the ramp with it.
    """
    h, w = darkness.shape
    d = np.asarray(darkness, dtype=np.float64)
    rho = screen_distance(h, w, cell, angle, row0=int(origin[1]), col0=int(origin[0]))
    r = dot_radius(d, dot_radius_table(float(cell), float(angle), bool(antialias)))
    if antialias:
        cov = np.clip(r - rho + 0.5, 0.0, 1.0)
        cov = np.where(d <= 0.0, 0.0, cov)
    else:
        cov = (rho < r).astype(np.float64)
    return np.where(d >= 1.0, 1.0, cov)


# -- lighting --------------------------------------------------------------------------------

def _luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb[..., 0] * LUMINANCE[0] + rgb[..., 1] * LUMINANCE[1] + rgb[..., 2] * LUMINANCE[2]


def lighting_value_reference(position: np.ndarray, normal: np.ndarray, packed: PackedLights, *,
                             ao: np.ndarray | None = None, visibility: np.ndarray | None = None) -> np.ndarray:
    """``I``: ambient + diffuse lighting of a white surface, as luminance (numpy, float64).

    Args:
        position, normal: ``(H, W, 3)`` view space.
        packed: :func:`rendergraph.render.lighting.pack_lights` of the scene's lights.
        ao: ``(H, W, 1)`` in [0, 1], scales the ambient term; default 1.
        visibility: ``(H, W, K)`` per shadow-casting light; default all lit.

    Returns:
        ``(H, W) float64``, ``>= 0``.
    """
    ndotl, atten, vis = direct_terms_reference(position, normal, packed, visibility)
    lum = _luminance(packed.radiance)
    direct = np.zeros(normal.shape[:2])
    for k in range(packed.count):
        direct += lum[k] * atten[..., k] * vis[..., k] * np.maximum(ndotl[..., k], 0.0)
    a = 1.0 if ao is None else np.clip(ao[..., 0].astype(np.float64), 0.0, 1.0)
    return float(_luminance(packed.ambient)) * a + direct


def halftone_reference(
    position: np.ndarray,
    normal: np.ndarray,
    albedo: np.ndarray,
    lights: Sequence[Light],
    view: np.ndarray,
    *,
    mask: np.ndarray | None = None,
    ao: np.ndarray | None = None,
    visibility: np.ndarray | None = None,
    cell: float = 8.0,
    angle: float = 45.0,
    antialias: bool = True,
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
    shades: Sequence[float] = DEFAULT_SHADES,
    white: float = 1.0,
    background: Sequence[float] = (1.0, 1.0, 1.0),
    origin: tuple[int, int] = (0, 0),
) -> np.ndarray:
    """Halftone shading as whole-buffer float64 numpy (the reference of :func:`halftone`).

    Args:
        position: ``(H, W, 3)`` view-space positions.
        normal: ``(H, W, 3)`` view-space unit normals (0 where empty).
        albedo: ``(H, W, 3)`` linear base colour of the ink.
        lights: the scene's lights.
        view: ``(4, 4)`` world-to-view matrix.
        mask: ``(H, W, 1)``; where 0 the output is ``background``. Default: all covered.
        ao: ``(H, W, 1)`` in [0, 1], scales the ambient lighting; default 1.
        visibility: ``(H, W, K)`` per shadow-casting direct light; default all lit.
        cell: screen cell side in pixels, > 0.
        angle: screen angle in degrees, counter-clockwise as displayed.
        antialias: ramp the dot edges over one pixel (else inked iff inside).
        thresholds, shades: the band table of the ink colour, applied to the tone (as in
            ``toon``).
        white: lighting value shown as bare paper (tone 1), > 0.
        background: paper colour, linear RGB: between the dots and where ``mask`` is 0.
        origin: ``(x0, y0)``, the image coordinates of the buffers' top-left pixel (a screen
            tile's; the camera's window): the dot screen is fixed to the whole image.

    Returns:
        ``(H, W, 3) float32`` linear colour, finite.

    Raises:
        ValueError: invalid band table, ``cell <= 0``, a non-finite angle or ``white <= 0``.
    """
    _check_screen(thresholds, shades, cell, angle, white)
    packed = pack_lights(lights, view)
    tone = np.clip(lighting_value_reference(position, normal, packed, ao=ao, visibility=visibility) / white,
                   0.0, 1.0)
    cov = dot_coverage_reference(1.0 - tone, cell, angle, antialias, origin=origin)[..., None]
    ink = albedo.astype(np.float64) * np.asarray(shades, dtype=np.float64)[band_index(tone, thresholds)][..., None]
    paper = np.asarray(background, dtype=np.float64)
    color = paper + cov * (ink - paper)
    if mask is not None:
        color = np.where(mask.astype(np.float64) > 0.0, color, paper)
    return np.minimum(color, np.finfo(np.float32).max).astype(np.float32)


def _check_screen(thresholds: Sequence[float], shades: Sequence[float], cell: float, angle: float,
                  white: float) -> None:
    why = check_bands(thresholds, shades)
    if why:
        raise ValueError(f"halftone: {why}")
    if not (cell > 0 and math.isfinite(cell)):
        raise ValueError(f"halftone: cell must be a finite number of pixels > 0, got {cell!r}")
    if not math.isfinite(angle):
        raise ValueError(f"halftone: angle must be a finite number of degrees, got {angle!r}")
    if not (white > 0 and math.isfinite(white)):
        raise ValueError(f"halftone: white must be finite and > 0, got {white!r}")


def halftone(position, normal, albedo, lights, view, *, mask=None, ao=None, visibility=None, cell=8.0, angle=45.0,
             antialias=True, thresholds=DEFAULT_THRESHOLDS, shades=DEFAULT_SHADES, white=1.0,
             background=(1.0, 1.0, 1.0), origin=(0, 0)) -> np.ndarray:
    """Same contract as :func:`halftone_reference`, one fused parallel pass (numba)."""
    _check_screen(thresholds, shades, cell, angle, white)
    h, w = normal.shape[:2]
    check_sizes(h, w, position=position, albedo=albedo, mask=mask, ao=ao, visibility=visibility)
    packed = pack_lights(lights, view)
    ca, sa = screen_axes(cell, angle)
    radii = dot_radius_table(float(cell), float(angle), bool(antialias))
    dummy = np.zeros((1, 1, 1), np.float32)
    out = np.empty((h, w, 3), dtype=np.float32)
    for_blocks(halftone_kernel, h, position, normal, albedo, dummy if mask is None else mask,
               dummy if ao is None else ao, dummy if visibility is None else visibility, packed,
               float(_luminance(packed.ambient)), np.ascontiguousarray(_luminance(packed.radiance)),
               np.asarray(thresholds, dtype=np.float64).reshape(-1), np.asarray(shades, dtype=np.float64),
               float(white), float(cell), ca, sa, radii, bool(antialias),
               np.asarray(background, dtype=np.float64), mask is not None, ao is not None,
               visibility is not None, int(origin[0]), int(origin[1]), out, block=8)
    return out
