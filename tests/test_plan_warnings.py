"""Plan warnings: a valid graph that will run, but probably not as meant -- the scene node's
``supersample`` with nothing resolving the samples before a requested image."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import pytest

from rendergraph import Executor, Graph, Input, Output, Pass, compile_graph, param, register_pass
from rendergraph.buffers import COLOR
from rendergraph.compile import PlanWarning

GRAPHS = Path(__file__).parent.parent / "graphs"


def compiled(graph: Graph, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plan = compile_graph(graph, **kw)
    issued = [str(w.message) for w in caught if issubclass(w.category, PlanWarning)]
    assert issued == plan.warnings
    return plan


def phong(supersample: int) -> Graph:
    g = Graph.load(GRAPHS / "phong.json")
    g.set_param("scene", "supersample", supersample)
    return g


def test_supersampling_that_nothing_resolves_is_a_warning_naming_the_output_and_the_fix():
    plan = compiled(phong(4))
    assert len(plan.warnings) == 1
    text = plan.warnings[0]
    assert text.startswith(f"{GRAPHS / 'phong.json'}: node 'scene' (scene): supersample=4 ")
    assert "requested output 'tm.image'" in text and "4 times as wide and as tall" in text
    assert "add a resolve node with factor 4" in text and "graphs/cryptomatte.json" in text


def test_the_warning_is_true_the_picture_is_that_much_larger():
    g = phong(2)
    g.set_param("scene", "width", 8)
    g.set_param("scene", "height", 6)
    with pytest.warns(PlanWarning, match="2 times as wide"):
        out = Executor().run(g)["tm.image"]
    assert out.shape == (12, 16, 3)


def test_no_warning_without_supersampling_or_with_its_resolve():
    assert compiled(phong(1)).warnings == []
    assert compiled(Graph.load(GRAPHS / "cryptomatte.json")).warnings == []  # resolved by 'aa'
    for name in sorted(p.stem for p in GRAPHS.glob("*.json")):  # every shipped graph as it is
        assert compiled(Graph.load(GRAPHS / f"{name}.json")).warnings == [], name


def test_a_resolve_of_another_factor_is_a_warning():
    g = Graph.load(GRAPHS / "cryptomatte.json")
    g.set_param("aa", "factor", 2)
    (text,) = compiled(g).warnings
    assert "supersample=4, but node 'aa' (resolve) resolves by a factor of 2" in text
    assert text.endswith("set its factor to 4 too")


def test_every_unresolved_image_is_named_once():
    plan = compiled(phong(2), outputs=["tm.image", "gb.mask", "scene.scene"])
    (text,) = plan.warnings
    assert "requested outputs 'tm.image', 'gb.mask':" in text and "scene.scene" not in text  # not an image


def test_with_a_resolve_in_the_plan_other_outputs_at_the_sample_resolution_are_taken_as_meant():
    g = Graph.load(GRAPHS / "cryptomatte.json")
    assert compiled(g, outputs=["tm.image", "gb.mask", "gb.object_id"]).warnings == []


@register_pass("toy_my_resolve")
class MyResolve(Pass):
    """A third-party resolve: it says which parameter is its factor."""

    color = Input(COLOR)
    out = Output(COLOR)
    resolves_supersample: ClassVar[str] = "by"

    @dataclass(frozen=True)
    class Params:
        by: int = param(2, choices=(1, 2, 4))

    def run(self, color):
        return {"out": color[::self.params.by, ::self.params.by]}


def test_any_pass_that_declares_it_resolves_counts():
    g = phong(2)
    g.add("aa", "toy_my_resolve", {"color": "lit.color"})
    g.connect("tm", "color", "aa.out")
    assert compiled(g).warnings == []
    g.set_param("aa", "by", 4)
    (text,) = compiled(g).warnings
    assert "node 'aa' (toy_my_resolve) resolves by a factor of 4" in text
