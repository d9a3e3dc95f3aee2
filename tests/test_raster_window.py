"""The rasterizer's window (a screen tile): each pixel exactly as the whole image has it."""

from __future__ import annotations

import numpy as np
import pytest

from rendergraph.errors import ParameterError
from rendergraph.render import transforms
from rendergraph.render.raster import rasterize
from rendergraph.scene import builtin_scene


def _teapot_clip(width: int, height: int, near_cut: bool = False):
    scene = builtin_scene("builtin:teapot").with_resolution(width, height)
    cam = scene.camera
    if near_cut:  # the camera inside the bounds: the near plane clips triangles
        scene = scene.with_camera(type(cam)(cam.target + (cam.position - cam.target) * 0.05, cam.target, cam.up,
                                            cam.fov_y_deg, 0.05, cam.far, width, height))
    g = scene.geometry()
    view = transforms.look_at(scene.camera.position, scene.camera.target, scene.camera.up)
    proj = transforms.perspective(scene.camera.fov_y_deg, width / height, scene.camera.near, scene.camera.far)
    clip = transforms.transform_points(proj @ view, g.positions)
    return clip, g.faces


def _windows(width: int, height: int, rng) -> list[tuple[int, int, int, int]]:
    out = [(0, 0, width, height), (0, 0, 1, 1), (width - 1, height - 1, 1, 1), (width - 1, 0, 1, height),
           (0, height - 1, width, 1), (width // 3, height // 4, width // 2, height // 2)]
    for _ in range(6):
        x0, y0 = int(rng.integers(0, width)), int(rng.integers(0, height))
        out.append((x0, y0, int(rng.integers(1, width - x0 + 1)), int(rng.integers(1, height - y0 + 1))))
    return out


@pytest.mark.parametrize("size", [(64, 48), (37, 53)])
@pytest.mark.parametrize("near_cut", [False, True])
def test_a_window_is_the_crop_of_the_whole_image(size, near_cut):
    width, height = size
    clip, faces = _teapot_clip(width, height, near_cut)
    whole = rasterize(clip, faces, width, height, overdraw=True)
    assert (whole.face_id >= 0).any()
    for x0, y0, w, h in _windows(width, height, np.random.default_rng(width + near_cut)):
        tile = rasterize(clip, faces, width, height, overdraw=True, window=(x0, y0, w, h))
        crop = (slice(y0, y0 + h), slice(x0, x0 + w))
        assert tile.face_id.shape == (h, w)
        assert np.array_equal(tile.face_id, whole.face_id[crop]), (x0, y0, w, h)
        assert np.array_equal(tile.bary, whole.bary[crop])  # bit for bit, not approximately
        assert np.array_equal(tile.ndc_z, whole.ndc_z[crop])
        assert np.array_equal(tile.overdraw, whole.overdraw[crop])


def test_tiles_cover_the_image_exactly():
    width, height = 50, 30
    clip, faces = _teapot_clip(width, height)
    whole = rasterize(clip, faces, width, height)
    assembled = np.full((height, width), -2, dtype=np.int32)
    for y0 in range(0, height, 16):
        for x0 in range(0, width, 16):
            w, h = min(16, width - x0), min(16, height - y0)
            assembled[y0:y0 + h, x0:x0 + w] = rasterize(clip, faces, width, height, window=(x0, y0, w, h)).face_id
    assert np.array_equal(assembled, whole.face_id)


def test_a_one_pixel_image():
    clip, faces = _teapot_clip(1, 1)
    whole = rasterize(clip, faces, 1, 1)
    tile = rasterize(clip, faces, 1, 1, window=(0, 0, 1, 1))
    assert np.array_equal(whole.face_id, tile.face_id) and np.array_equal(whole.ndc_z, tile.ndc_z)


@pytest.mark.parametrize("window", [(0, 0, 0, 4), (-1, 0, 4, 4), (5, 0, 4, 4), (0, 0, 9, 1), "abc"])
def test_a_window_outside_the_image_is_refused(window):
    clip, faces = _teapot_clip(8, 8)
    with pytest.raises(ParameterError, match="window"):
        rasterize(clip, faces, 8, 8, window=window)
