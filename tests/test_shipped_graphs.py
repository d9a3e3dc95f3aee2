"""Every graph in graphs/ validates and runs end to end (small), with a finite, non-trivial output."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rendergraph import Executor, Graph

GRAPHS = sorted((Path(__file__).parent.parent / "graphs").glob("*.json"))


@pytest.mark.parametrize("path", GRAPHS, ids=lambda p: p.stem)
def test_shipped_graph_runs(path):
    g = Graph.load(path)
    sets = [f"{n.id}.{dim}=40" for n in g.nodes.values() if n.pass_name == "scene" for dim in ("width", "height")]
    r = Executor().run(g, overrides=sets)
    for ref in r.plan.requested:
        value = r[str(ref)]
        assert isinstance(value, np.ndarray) and value.shape[:2] == (40, 40), ref
        finite = value[np.isfinite(value)] if value.dtype.kind == "f" else value
        assert finite.size and float(finite.max()) > float(finite.min()), f"{ref} is constant"


def test_every_figure_of_the_seed_report_has_a_graph():
    names = {p.stem for p in GRAPHS}
    assert {"deferred", "toon", "halftone", "halftone_ao_shadows", "line_art", "wireframe", "phong"} <= names
