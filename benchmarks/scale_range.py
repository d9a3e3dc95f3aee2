"""Where the renderer stops being scale-invariant: the measurement behind rendergraph.scene.limits.

Renders the teapot-on-a-plane scene (auto-framed camera, a shadow-casting sun) scaled by each
factor through the shipped graphs and compares each 8-bit image with the one at scale 1. The
scene limits are lifted for the run (the point is to see what happens past them). Prints
JSON: per scale, the largest difference in 8-bit levels and the number of pixels off by more
than one, per graph, or the error raised.

    python benchmarks/scale_range.py [--size 32] [--scales 1e-38,1e-34,1e-30,1e15,3e15,1e16]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import warnings
from pathlib import Path

import numpy as np

GRAPHS = Path(__file__).resolve().parent.parent / "graphs"
SHIPPED = ["phong", "deferred", "ssao", "shadow", "toon", "line_art", "wireframe", "halftone"]


def lift_limits() -> None:
    """Disable the load-time checks of rendergraph.scene.limits in this process."""
    from rendergraph.scene import framing, model, validate

    model.MAX_CAMERA_COORDINATE = float("inf")
    model.MIN_LENGTH = 0.0
    framing.MIN_LENGTH = 0.0
    validate.MIN_LENGTH = 0.0
    model.coordinate_problem = lambda *a, **k: None
    validate.coordinate_problem = lambda *a, **k: None


def scene_file(folder: Path, scale: float) -> Path:
    path = folder / f"scaled_{scale:g}.json"
    path.write_text(json.dumps({
        "format": "rendergraph.scene", "version": 1,
        "lights": [{"type": "ambient", "intensity": 0.2},
                   {"type": "directional", "direction": [-1, -2, -1], "casts_shadows": True}],
        "objects": [{"primitive": "teapot", "transform": {"scale": scale}},
                    {"primitive": "plane", "transform": {"scale": 6 * scale}}]}))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=32)
    parser.add_argument("--scales", default="1e-38,1e-34,1e-30,1e15,3e15,1e16")
    args = parser.parse_args()
    lift_limits()
    from rendergraph import Executor, Graph

    ex = Executor()
    overrides = [f"scene.width={args.size}", f"scene.height={args.size}"]
    out: dict[str, dict[str, object]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        reference = {}
        for scale in [1.0] + [float(s) for s in args.scales.split(",")]:
            row: dict[str, object] = {}
            for name in SHIPPED:
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        result = ex.run(Graph.load(GRAPHS / f"{name}.json"), scene=str(scene_file(Path(tmp), scale)),
                                        overrides=overrides)
                    image = np.asarray(result.outputs[str(result.plan.requested[0])], dtype=np.int16)
                except Exception as exc:  # noqa: BLE001 - past the limits anything may fail; report it
                    row[name] = f"{type(exc).__name__}: {str(exc)[:120]}"
                    continue
                if scale == 1.0:
                    reference[name] = image
                    continue
                diff = np.abs(image - reference[name])
                row[name] = {"max_levels": int(diff.max()), "pixels_off_by_more_than_1": int((diff > 1).sum())}
            if scale != 1.0:
                out[f"{scale:g}"] = row
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
