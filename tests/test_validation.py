"""Bad graphs: each fixture is one mistake (or, in MULTI, several independent ones); the
message must name the place and the fix, and every problem found is reported at once."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rendergraph import Graph, compile_graph
from rendergraph.errors import (
    BufferTypeError,
    ConnectionError_,
    CycleError,
    GraphError,
    GraphSyntaxError,
    GraphValidationError,
    ParameterError,
    RenderGraphError,
    UnknownPassError,
)

BAD = Path(__file__).parent / "data" / "bad_graphs"

CASES = [
    ("malformed_json", GraphSyntaxError, ["line 4, column 3", "invalid JSON"]),
    ("unknown_pass", UnknownPassError, ["node 'a'", "unknown pass 'toy_sourse'", "did you mean 'toy_source'"]),
    ("unknown_param", ParameterError, ["node 'a' (toy_source)", "unknown parameter 'widht'", "did you mean 'width'"]),
    ("illtyped_param", ParameterError, ["parameter 'width'", "expected int, got str 'wide'", "default is 8"]),
    ("out_of_range_param", ParameterError, ["parameter 'width'", "must be >= 1, got 0"]),
    ("missing_input", ConnectionError_, ["node 'b' (toy_add)", "required input 'a'", "is not connected",
                                         "\"a\": \"a.out\""]),
    ("missing_node", ConnectionError_, ["input 'a' is wired to 'scr.out'", "no node 'scr'", "did you mean 'src.out'"]),
    ("missing_port", ConnectionError_, ["node 'src' (toy_source) has no output 'outt'", "did you mean 'src.out'"]),
    ("unknown_input_port", ConnectionError_, ["has no input 'c'", "its inputs are: a, b"]),
    ("type_mismatch", BufferTypeError, ["node 'w' (toy_needs_world)", "input 'normal' expects float32x3 normal/world",
                                        "got float32x3 normal/view from 'n.normal'"]),
    ("duplicate_id", GraphError, ["duplicate node id 'a'", "nodes[0] and nodes[1]"]),
    ("cycle", CycleError, ["cycle: x -> y -> z -> x"]),
    ("no_outputs", GraphError, ["no outputs requested", "--output"]),
    ("bad_output_ref", GraphError, ["requested output 'b.out'", "the nodes are: a"]),
    ("bad_wiring_syntax", GraphError, ["'src'", "not of the form \"node.port\""]),
    ("unknown_top_key", GraphError, ["unknown key 'nodez'", "did you mean 'nodes'"]),
    ("unknown_node_key", GraphError, ["unknown key 'param' in nodes[0]", "did you mean 'params'"]),
    ("wrong_version", GraphError, ["version 7 is not supported"]),
    ("not_an_object", GraphError, ["must hold a JSON object"]),
    ("duplicate_key", GraphSyntaxError, ["key 'width' appears twice"]),
    ("code_as_pass", UnknownPassError, ["unknown pass 'os:system'"]),
]


@pytest.mark.parametrize("name, exc_type, fragments", CASES, ids=[c[0] for c in CASES])
def test_bad_graph_message(name, exc_type, fragments):
    path = BAD / f"{name}.json"
    with pytest.raises(exc_type) as info:
        compile_graph(Graph.load(path))
    message = str(info.value)
    # Every message starts with the file it is about, is one paragraph, and says what to do.
    assert message.startswith(str(path)), message
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in {message!r}"


# Fixtures with several independent mistakes: the classes of the problems, in report order.
MULTI = [
    ("three_mistakes", [ParameterError, BufferTypeError, GraphError],
     ["unknown parameter 'widht'", "input 'normal' expects float32x3 normal/world", "has no output 'outt'"]),
]


def test_every_fixture_is_covered():
    assert {p.stem for p in BAD.glob("*.json")} == {c[0] for c in CASES} | {c[0] for c in MULTI}


@pytest.mark.parametrize("name, classes, fragments", MULTI, ids=[c[0] for c in MULTI])
def test_every_problem_is_reported_at_once(name, classes, fragments):
    path = BAD / f"{name}.json"
    with pytest.raises(GraphValidationError) as info:
        compile_graph(Graph.load(path))
    err = info.value
    assert [type(p) for p in err.problems] == classes
    lines = str(err).split("\n")
    # A summary line naming the file, then one line per problem, each a complete message.
    assert lines[0] == f"{path}: the graph has {len(classes)} problems:"
    assert len(lines) == 1 + len(classes)
    for i, (line, problem, fragment) in enumerate(zip(lines[1:], err.problems, fragments), 1):
        assert line == f"  {i}. {problem}"
        assert str(problem).startswith(str(path)) and fragment in line
    assert isinstance(err, GraphError) and isinstance(err, ValueError)


def _graph(nodes, outputs):
    return Graph.from_json({"version": 1, "nodes": nodes, "outputs": outputs}, source="g.json")


def _problems(graph):
    with pytest.raises(RenderGraphError) as info:
        compile_graph(graph)
    return getattr(info.value, "problems", [info.value])


def test_a_node_with_an_unknown_pass_is_not_wiring_checked():
    # Its ports are unknown: neither its own inputs nor its consumers' wiring to it can be judged.
    problems = _problems(_graph([{"id": "a", "pass": "toy_sourse", "inputs": {"x": "nowhere.out"}},
                                 {"id": "b", "pass": "toy_add", "inputs": {"a": "a.whatever"}}], ["b.out", "a.out"]))
    assert [type(p) for p in problems] == [UnknownPassError]


def test_bad_params_still_let_consumers_be_checked():
    # toy_source's outputs do not depend on its parameters, so b's typo is found too.
    problems = _problems(_graph([{"id": "a", "pass": "toy_source", "params": {"width": 0, "heigth": 2}},
                                 {"id": "b", "pass": "toy_add", "inputs": {"a": "a.outt"}}], ["b.out"]))
    assert [(type(p), p.node, p.param or p.port) for p in problems] == [
        (ParameterError, "a", "width"), (ParameterError, "a", "heigth"), (ConnectionError_, "b", "a")]


def test_no_cycle_check_while_an_input_names_a_missing_node():
    # Fixing 'srcc' rewires the graph, so whether it has a cycle is not yet known.
    nodes = [{"id": "src", "pass": "toy_source"},
             {"id": "x", "pass": "toy_add", "inputs": {"a": "srcc.out", "b": "y.out"}},
             {"id": "y", "pass": "toy_add", "inputs": {"a": "x.out"}}]
    assert [type(p) for p in _problems(_graph(nodes, ["y.out"]))] == [ConnectionError_]
    nodes[1]["inputs"]["a"] = "src.out"
    problems = _problems(_graph(nodes, ["y.out", "src.nope"]))  # a cycle and a bad output: both
    assert [type(p) for p in problems] == [CycleError, GraphError]


def test_a_misspelt_input_is_not_also_reported_unconnected():
    problems = _problems(_graph([{"id": "src", "pass": "toy_source"},
                                 {"id": "b", "pass": "toy_add", "inputs": {"aa": "src.out"}}], ["b.out"]))
    assert len(problems) == 1 and "did you mean 'a'" in str(problems[0])


def test_cli_lists_every_problem(capsys):
    from rendergraph.cli.main import main

    path = str(BAD / "three_mistakes.json")
    assert main(["validate", path]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rendergraph: error: {path}: the graph has 3 problems:") and "Traceback" not in err
    assert err.count("\n  ") == 3


def test_reraised_errors_keep_their_attributes():
    # Context is added with with_context(): same class, every attribute, the location once.
    with pytest.raises(BufferTypeError) as info:
        compile_graph(Graph.load(BAD / "type_mismatch.json"))
    err = info.value
    assert err.expected.space == "world" and err.got.space == "view"
    again = err.with_context(file="other.json", node="other", port="p", pass_name="p2")
    assert type(again) is BufferTypeError and str(again) == str(err)  # the location was already known
    assert (again.file, again.node, again.port) == (err.file, err.node, err.port)
    assert again.expected is err.expected and again.got is err.got and again.hint == err.hint

    with pytest.raises(CycleError) as info:
        compile_graph(Graph.load(BAD / "cycle.json"))
    assert info.value.cycle == ["x", "y", "z", "x"]

    bare = CycleError("the graph has a cycle: a -> a", hint="remove one", cycle=["a", "a"])
    placed = bare.with_context(file="g.json", node="a", pass_name="toy_add")
    assert str(placed) == "g.json: node 'a' (toy_add): the graph has a cycle: a -> a; remove one"
    assert placed.cycle == ["a", "a"] and placed.message == bare.message and str(bare).startswith("the graph")
    assert str(placed.with_context(file="h.json")) == str(placed)  # never prefixed twice

    with pytest.raises(UnknownPassError) as info:
        compile_graph(Graph.load(BAD / "unknown_pass.json"))
    assert info.value.unknown == "toy_sourse" and "did you mean" in info.value.hint


def test_errors_subclass_the_builtin_a_caller_would_catch():
    assert issubclass(ParameterError, ValueError)
    assert issubclass(BufferTypeError, TypeError)
    with pytest.raises(FileNotFoundError):
        Graph.load(BAD / "does_not_exist.json")


def test_errors_carry_their_location():
    with pytest.raises(BufferTypeError) as info:
        compile_graph(Graph.load(BAD / "type_mismatch.json"))
    err = info.value
    assert (err.node, err.port) == ("w", "normal")
    assert err.extra["expected"].space == "world" and err.extra["got"].space == "view"


def test_a_graph_file_never_imports_code(tmp_path):
    # A pass name that looks like an import path is just an unknown name: nothing is imported.
    marker = tmp_path / "pwned"
    g = Graph.loads('{"version": 1, "nodes": [{"id": "a", "pass": "builtins:exec"}], "outputs": ["a.out"]}')
    with pytest.raises(UnknownPassError):
        compile_graph(g)
    assert not marker.exists()


@pytest.mark.parametrize("name", ["cycle", "type_mismatch", "malformed_json", "missing_input"])
def test_cli_prints_message_without_traceback_and_exits_2(name, capsys):
    from rendergraph.cli.main import main

    path = str(BAD / f"{name}.json")
    assert main(["validate", path]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rendergraph: error: {path}") and "Traceback" not in err
    assert main(["--debug", "validate", path]) == 2
    assert "Traceback" in capsys.readouterr().err
    assert main(["validate", path, "--debug"]) == 2  # after the subcommand too
    err = capsys.readouterr().err
    assert "Traceback" in err and err.rstrip().splitlines()[-1].startswith(f"rendergraph: error: {path}")


def test_debug_works_before_and_after_every_subcommand():
    from rendergraph.cli.main import _build_parser

    parser = _build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, subparser in sub.choices.items():
        assert any("--debug" in a.option_strings for a in subparser._actions), name
    for argv in (["run", "g.json"], ["validate", "g.json"], ["passes"], ["compare", "a.exr", "b.exr"]):
        assert parser.parse_args(argv).debug is False
        assert parser.parse_args(["--debug", *argv]).debug is True
        assert parser.parse_args([*argv, "--debug"]).debug is True
        assert parser.parse_args(["--debug", *argv, "--debug"]).debug is True


@pytest.mark.parametrize("name", ["malformed_json", "unknown_pass"])
def test_cli_subprocess_exit_status(name):
    proc = subprocess.run([sys.executable, "-m", "rendergraph", "run", str(BAD / f"{name}.json")],
                          capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "rendergraph: error:" in proc.stderr


def test_ok_graph_compiles():
    from toypasses import chain_graph

    plan = compile_graph(chain_graph(2))
    assert [n.id for n in plan.order] == ["src", "add1", "add2"]
    assert not plan.pruned
    # Each node learned which of its outputs the graph needs.
    assert [n.demanded for n in plan.order] == [frozenset({"out"})] * 3


def test_set_override_validated():
    from toypasses import chain_graph

    from rendergraph.compile import apply_overrides

    g = apply_overrides(chain_graph(1), ["add1.k=200"])
    with pytest.raises(ParameterError, match="must be <= 100"):
        compile_graph(g)
    with pytest.raises(GraphError, match="did you mean 'add1'"):
        apply_overrides(chain_graph(1), ["addd1.k=2"])
    with pytest.raises(RenderGraphError, match="NODE.PARAM=VALUE"):
        apply_overrides(chain_graph(1), ["k=2"])
