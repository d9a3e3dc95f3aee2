"""Animated images from 8-bit frames: GIF and animated PNG (APNG), both written by Pillow.

APNG keeps every frame's 24-bit colour exactly (browsers, GitHub and most viewers play it);
GIF has 256 colours per frame, chosen per frame by Pillow's quantiser, and plays everywhere.
Files are written atomically (:mod:`rendergraph.atomic`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from PIL import Image

from .atomic import atomic_path
from .fileerrors import file_error
from .imageio import ImageFileError

__all__ = ["ANIMATION_SUFFIXES", "write_animation"]

#: Suffixes :func:`write_animation` writes.
ANIMATION_SUFFIXES = (".gif", ".png")


def write_animation(path: str | os.PathLike[str], frames: Sequence[np.ndarray], *, fps: float = 12.0,
                    loop: bool = True) -> None:
    """Write ``frames`` as one animated image, the format from the suffix (``.gif`` or ``.png``).

    Args:
        path: destination; ``.gif`` or ``.png`` (APNG).
        frames: ``(H, W, 3)`` uint8 images, all the same size, at least one.
        fps: frames per second (each frame shows ``round(1000 / fps)`` ms).
        loop: play forever (else once).

    Raises:
        ImageFileError: another suffix, no frames, frames of different sizes or types, or
            the file cannot be written.
    """
    where = os.fspath(path)
    suffix = os.path.splitext(where)[1].lower()
    if suffix not in ANIMATION_SUFFIXES:
        raise ImageFileError(f"cannot write an animation as {suffix or 'a file without a suffix'}", file=where,
                             hint="name it .gif or .png (an animated PNG)")
    if not frames:
        raise ImageFileError("no frames to write", file=where)
    shape = np.shape(frames[0])
    for i, f in enumerate(frames):
        a = np.asarray(f)
        if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3 or a.shape != shape:
            raise ImageFileError(f"frame {i} is {a.dtype} {a.shape}; every frame must be uint8 {shape}", file=where)
    if not fps > 0:
        raise ImageFileError(f"fps must be positive, got {fps!r}", file=where)
    pictures = [Image.fromarray(np.ascontiguousarray(f)) for f in frames]
    options: dict[str, object] = {"save_all": True, "append_images": pictures[1:],
                                  "duration": max(1, round(1000.0 / fps))}
    if loop:
        options["loop"] = 0
    if suffix == ".gif":
        options["disposal"] = 1
    with atomic_path(where) as tmp:
        try:
            pictures[0].save(tmp, format="GIF" if suffix == ".gif" else "PNG", **options)
        except OSError as exc:
            if exc.errno is not None:  # the file system's refusal: in words, about the target
                raise file_error(exc, where) from None
            raise ImageFileError(f"cannot write the animation: {exc}", file=where) from None
