"""Every graph in graphs/ validates and runs end to end at 96x96, with a finite, non-trivial
output that matches its checked-in golden reference (tests/golden/<graph>.<node>.<port>.png/.exr).

The references are compared through the public testing module (the ``golden`` fixture of
``rendergraph.pytest_plugin``). When a change of output is intended -- a new default, a fixed
bug -- regenerate them with one command::

    pytest tests/test_shipped_graphs.py --rendergraph-update-golden

look at the new images, and commit them in a commit whose message says why they changed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph.testing import Tolerance, check_golden

GRAPHS = sorted((Path(__file__).parent.parent / "graphs").glob("*.json"))
SIZE = 96

# 8-bit images (every graph that ends in `tonemap`). Rule 1: at most 0.5% of the pixels may
# change at all. A float within a few ulps of an 8-bit rounding boundary lands on either side
# when numpy's or numba's pow/exp differ in the last bits (CPU dispatch, library versions):
# moving the tone mapper's input by 16 float32 ulps moves 0 to 4 pixels (<= 0.05%) by one
# level in each of these graphs (`python benchmarks/golden_sensitivity.py`), so 0.5% is a
# tenfold margin. Rule 2: no pixel by more than one level -- switching back-face culling off
# changes only 4 or 5 pixels of the 96x96 teapot, by 100 levels or more, and must fail. (A
# toon or halftone band edge that flips between machines would fail rule 2 too: worth seeing.)
IMAGE_8BIT = [Tolerance(max_fraction=0.005), Tolerance(atol=1)]

# Float buffers are stored as half floats (a few KB each); the comparison adds exactly the
# rounding that costs (2**-11 relative, see check_golden), and these allow ulp-level
# differences of float32 arithmetic on top. Ids and coverage must match exactly: they come
# from the rasterizer's exact edge tests.
FLOAT = {
    "*": Tolerance(atol=1e-5),  # AO, visibility, colours, uv: values in [0, 1]-ish
    "gb.depth": Tolerance(rtol=1e-6),
    "gb.position": Tolerance(atol=1e-5, rtol=1e-6),
    "gb.normal": Tolerance(atol=0.01),  # degrees
    "gb.object_id": Tolerance(),
    "gb.material_id": Tolerance(),
    "gb.mask": Tolerance(),
    "sun.visibility": Tolerance(atol=1e-5),
}

TOLERANCES = {
    "ao_reference": FLOAT,
    "cryptomatte": IMAGE_8BIT,
    "deferred": IMAGE_8BIT,
    "gbuffer_debug": FLOAT,
    "gtao": FLOAT,
    "halftone": IMAGE_8BIT,
    "halftone_ao_shadows": IMAGE_8BIT,
    "line_art": IMAGE_8BIT,
    "phong": IMAGE_8BIT,
    "shadow": FLOAT,
    "shadow_reference": FLOAT,
    "ssao": FLOAT,
    "textured": IMAGE_8BIT,
    "toon": IMAGE_8BIT,
    "wireframe": IMAGE_8BIT,
}


def _run(path: Path, *extra: str):
    g = Graph.load(path)
    sets = [f"{n.id}.{dim}={SIZE}" for n in g.nodes.values() if n.pass_name == "scene" for dim in ("width", "height")]
    return Executor().run(g, overrides=[*sets, *extra])


@pytest.mark.parametrize("path", GRAPHS, ids=lambda p: p.stem)
def test_shipped_graph_runs(path, golden):
    r = _run(path)
    for ref in r.plan.requested:
        value = r[str(ref)]
        assert isinstance(value, np.ndarray) and value.shape[:2] == (SIZE, SIZE), ref
        finite = value[np.isfinite(value)] if value.dtype.kind == "f" else value
        assert finite.size and float(finite.max()) > float(finite.min()), f"{ref} is constant"
    golden.check(path.stem, r, tolerance=TOLERANCES[path.stem])


def test_every_shipped_graph_has_a_stated_tolerance():
    assert set(TOLERANCES) == {p.stem for p in GRAPHS}


@pytest.mark.parametrize("name, change", [("deferred", "gb.cull=back"), ("deferred", "ao.steps=5"),
                                          ("ssao", "ao_blur.mode=bilateral")])
def test_golden_comparison_catches_a_changed_default(name, change, golden, tmp_path):
    """The tolerances are tight enough to notice the changes regeneration exists for."""
    if golden.update:
        pytest.skip("references are being rewritten")
    r = _run(Path(__file__).parent.parent / "graphs" / f"{name}.json", change)
    with pytest.raises(AssertionError, match="golden comparison failed"):
        check_golden(golden.directory / name, r, tolerance=TOLERANCES[name], out_dir=tmp_path)
    assert list(tmp_path.glob("*.diff.png"))


def test_every_figure_of_the_seed_report_has_a_graph():
    names = {p.stem for p in GRAPHS}
    assert {"deferred", "toon", "halftone", "halftone_ao_shadows", "line_art", "wireframe", "phong"} <= names
