"""A camera (or a light's view) as OpenEXR's standard camera attributes, for EXR dumps.

OpenEXR's definitions (``StandardAttributes``, ``TechnicalIntroduction``), which differ from
ours, so every matrix is converted:

* ``worldToCamera`` (``M44f``): world to *camera space*, which in OpenEXR is RenderMan's:
  left-handed, +x right, +y up, **+z the viewing direction** (objects in front have z > 0).
  Ours is right-handed looking down -z, so the matrix is ``diag(1, 1, -1, 1) @ view``.
* ``worldToNDC`` (``M44f``): world to *NDC*, x right and **y down**, ``(0, 0)`` the top-left
  and ``(1, 1)`` the bottom-right corner of the display window (pixel edges, so pixel
  ``(i, j)``'s centre is at ``((j + 0.5) / W, (i + 0.5) / H)``); multiply, divide by w,
  discard z.  We keep z as OpenGL NDC z mapped to ``[0, 1]`` (0 at near, 1 at far).
* Imath multiplies row vectors (``p' = p M``), so both are stored transposed from our
  column-vector matrices: the translation is in the last row.
* ``screenWindowWidth``: the width of the image in the camera's ``z = 1`` plane,
  ``2 tan(fov_x / 2)`` (``2 / P[0][0]``); for an orthographic light map, the width of its
  box in scene units.  ``screenWindowCenter`` is ``(0, 0)`` (symmetric frusta).

The near and far planes and the depth convention have no standard attribute; they go into
the ``rendergraph/`` header (``near``, ``far``, ``depth``, ``camera``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..scene.model import Scene
    from .shadow_map import ShadowMap

#: OpenGL clip space -> OpenEXR NDC (x right in [0, 1], y down in [0, 1], z in [0, 1]).
CLIP_TO_EXR_NDC = np.array([[0.5, 0.0, 0.0, 0.5],
                            [0.0, -0.5, 0.0, 0.5],
                            [0.0, 0.0, 0.5, 0.5],
                            [0.0, 0.0, 0.0, 1.0]])
#: Our right-handed -z-forward view space -> OpenEXR's left-handed +z-forward camera space.
VIEW_TO_EXR_CAMERA = np.diag([1.0, 1.0, -1.0, 1.0])

DEPTH_CONVENTION = ("linear view depth: distance along the viewing axis (z of worldToCamera's space, -z of "
                    "rendergraph's view space) in scene units; +inf where empty; not NDC")


def near_far(projection: np.ndarray) -> tuple[float, float]:
    """The near and far distances of an OpenGL perspective or orthographic projection."""
    p = np.asarray(projection, dtype=np.float64)
    if p[3, 3] == 1.0:  # orthographic: z_ndc = p22 z + p23
        return float((p[2, 3] + 1.0) / p[2, 2]), float((p[2, 3] - 1.0) / p[2, 2])
    return float(p[2, 3] / (p[2, 2] - 1.0)), float(p[2, 3] / (p[2, 2] + 1.0))


def exr_camera_attributes(view: np.ndarray, projection: np.ndarray) -> dict[str, Any]:
    """``worldToCamera``, ``worldToNDC`` (row-vector ``(4, 4) float64``), ``screenWindowWidth``
    and ``screenWindowCenter`` of a world-to-view matrix and an OpenGL projection."""
    view = np.asarray(view, dtype=np.float64)
    projection = np.asarray(projection, dtype=np.float64)
    return {
        "worldToCamera": (VIEW_TO_EXR_CAMERA @ view).T,
        "worldToNDC": (CLIP_TO_EXR_NDC @ projection @ view).T,
        "screenWindowWidth": float(2.0 / projection[0, 0]),
        "screenWindowCenter": (0.0, 0.0),
    }


def scene_camera_attributes(scene: Scene) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(standard attributes, rendergraph header)`` of the scene's camera."""
    cam = scene.camera
    return exr_camera_attributes(cam.view_matrix(), cam.projection_matrix()), {
        "camera": "scene camera", "near": float(cam.near), "far": float(cam.far), "depth": DEPTH_CONVENTION,
        "fovY": float(cam.fov_y_deg)}


def shadow_map_camera_attributes(shadow_map: ShadowMap) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(standard attributes, rendergraph header)`` of a shadow map's light view."""
    near, far = near_far(shadow_map.projection)
    return exr_camera_attributes(shadow_map.view, shadow_map.projection), {
        "camera": f"shadow-casting light {shadow_map.light_index} ({shadow_map.kind}, "
                  f"{'orthographic' if shadow_map.kind == 'directional' else 'perspective'})",
        "near": near, "far": far,
        "depth": "light-space linear depth: distance along the light's viewing axis in scene units; "
                 "+inf where nothing was drawn"}
