"""The scene's lights as flat view-space arrays, shared by the shading passes.

:func:`pack_lights` turns ``Scene.lights`` into the arrays a numba shading kernel loops
over, with the same light codes and rules as the ``phong`` pass
(:mod:`rendergraph.render.phong`): ambient lights are summed into one radiance; directional
lights become the unit vector *towards* the light (``L = -direction``) in view space; point
lights their view-space position and falloff; every shadow-casting direct light gets the
next channel of the ``visibility`` buffer, in scene order.

:func:`direct_terms_reference` evaluates, per pixel and per direct light, ``N.L``, the
point-light attenuation and the visibility, as whole-buffer float64 numpy.  It is the
reference the stylized passes' kernels (``toon``, ``halftone``) are tested against.

Why device code is not shared here: numba's on-disk cache of a kernel is invalidated only
by edits to the kernel's own file, not to ``@njit`` helpers it calls from other modules, so
each kernel keeps its few lines of per-light math beside it.
"""

from __future__ import annotations

from typing import NamedTuple, TYPE_CHECKING

import numpy as np


if TYPE_CHECKING:
    from ..scene.model import Light
    from collections.abc import Sequence

#: Light kinds in :attr:`PackedLights.kinds`, as every shading kernel sees them.
DIRECTIONAL, POINT = 1, 2
#: Point lights closer than this (view-space units) are treated as this far, so inverse-square
#: falloff stays finite on a surface that touches the light.
MIN_LIGHT_DISTANCE = 1e-6

#: Rec. 709 / sRGB luminance weights of linear RGB, for scalar lighting values.
LUMINANCE = (0.2126, 0.7152, 0.0722)

__all__ = ["DIRECTIONAL", "POINT", "LUMINANCE", "MIN_LIGHT_DISTANCE", "PackedLights", "pack_lights",
           "direct_terms_reference"]


class PackedLights(NamedTuple):
    """The direct lights of a scene in view space, ``L`` of them, plus the summed ambient.

    Attributes:
        ambient: ``(3,) float64`` sum of the ambient lights' radiance.
        kinds: ``(L,) int64`` :data:`DIRECTIONAL` or :data:`POINT`.
        vecs: ``(L, 3) float64``: a directional light's unit view-space vector towards the
            light; a point light's view-space position.
        radiance: ``(L, 3) float64`` linear RGB ``color * intensity``.
        falloff: ``(L, 3) float64`` point-light ``(constant, linear, quadratic)``.
        shadow_channel: ``(L,) int64`` channel of the ``visibility`` buffer, -1 for lights
            that cast no shadow.
    """

    ambient: np.ndarray
    kinds: np.ndarray
    vecs: np.ndarray
    radiance: np.ndarray
    falloff: np.ndarray
    shadow_channel: np.ndarray

    @property
    def count(self) -> int:
        """Number of direct (directional and point) lights."""
        return int(self.kinds.shape[0])


def pack_lights(lights: Sequence[Light], view: np.ndarray) -> PackedLights:
    """Pack ``lights`` for a kernel, moving directions and positions into view space.

    Args:
        lights: the scene's lights, in scene order.
        view: ``(4, 4) float64`` world-to-view matrix (rigid).

    Returns:
        :class:`PackedLights`; its arrays are contiguous and ready to pass to numba.
    """
    rot, shift = view[:3, :3], view[:3, 3]
    ambient = np.zeros(3)
    kinds, vecs, rad, fall, chan = [], [], [], [], []
    shadow_index = 0
    for light in lights:
        if light.kind == "ambient":
            ambient += light.radiance
            continue
        if light.kind == "directional":
            d = -(rot @ np.asarray(light.direction, dtype=np.float64))
            kinds.append(DIRECTIONAL)
            vecs.append(d / np.linalg.norm(d))
        else:
            kinds.append(POINT)
            vecs.append(rot @ np.asarray(light.position, dtype=np.float64) + shift)
        rad.append(light.radiance)
        fall.append(light.falloff)
        chan.append(shadow_index if light.casts_shadows else -1)
        shadow_index += bool(light.casts_shadows)
    return PackedLights(
        ambient=ambient,
        kinds=np.array(kinds, dtype=np.int64),
        vecs=np.array(vecs, dtype=np.float64).reshape(-1, 3),
        radiance=np.array(rad, dtype=np.float64).reshape(-1, 3),
        falloff=np.array(fall, dtype=np.float64).reshape(-1, 3),
        shadow_channel=np.array(chan, dtype=np.int64),
    )


def direct_terms_reference(position: np.ndarray, normal: np.ndarray, packed: PackedLights,
                           visibility: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-pixel, per-light ``N.L``, attenuation and visibility (numpy, float64).

    Args:
        position: ``(H, W, 3)`` view-space positions.
        normal: ``(H, W, 3)`` view-space unit normals (0 where empty).
        packed: from :func:`pack_lights`.
        visibility: ``(H, W, K)`` in [0, 1], channel k for the k-th shadow-casting light;
            lights whose channel is missing are unshadowed. ``None``: all lit.

    Returns:
        ``(ndotl, atten, vis)``, each ``(H, W, L) float64``: ``N.L`` (not clamped; 0 where
        the normal is 0), the point-light attenuation ``1 / (c + l d + q d^2)`` with ``d``
        clamped to at least :data:`MIN_LIGHT_DISTANCE` (1 for directional lights), and the
        visibility clipped to [0, 1].
    """
    h, w = normal.shape[:2]
    n = normal.astype(np.float64)
    p = position.astype(np.float64)
    count = packed.count
    ndotl = np.zeros((h, w, count))
    atten = np.ones((h, w, count))
    vis = np.ones((h, w, count))
    for k in range(count):
        if packed.kinds[k] == DIRECTIONAL:
            l_dir = np.broadcast_to(packed.vecs[k], (h, w, 3))
        else:
            to_l = packed.vecs[k] - p
            dist = np.linalg.norm(to_l, axis=-1, keepdims=True)
            l_dir = np.divide(to_l, dist, out=np.zeros_like(to_l), where=dist > 0)
            c, lin, q = packed.falloff[k]
            d = np.maximum(dist[..., 0], MIN_LIGHT_DISTANCE)
            atten[..., k] = 1.0 / (c + lin * d + q * d * d)
        # Sum the three products left to right, as the kernels do, so band decisions agree
        # bit for bit.
        ndotl[..., k] = n[..., 0] * l_dir[..., 0] + n[..., 1] * l_dir[..., 1] + n[..., 2] * l_dir[..., 2]
        ch = int(packed.shadow_channel[k])
        if visibility is not None and 0 <= ch < visibility.shape[2]:
            vis[..., k] = np.clip(visibility[..., ch].astype(np.float64), 0.0, 1.0)
    return ndotl, atten, vis
