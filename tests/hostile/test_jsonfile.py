"""The strict JSON reader, rule by rule (rendergraph.jsonfile)."""

from __future__ import annotations

import json
import sys

import pytest

from rendergraph.errors import GraphSyntaxError
from rendergraph.jsonfile import MAX_DEPTH, JsonValueError, parse_json, parse_json_value


def parse(text: str):
    return parse_json(text, source="f.json", error=GraphSyntaxError)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_literals_are_refused_with_line_and_column(literal: str) -> None:
    # Rule: RFC 8259 has no NaN or Infinity; Python's json accepts them, the reader does not.
    with pytest.raises(GraphSyntaxError, match=rf"f.json: line 3, column 8: {literal} is not a JSON number") as info:
        parse('{\n  "a": 1,\n  "b": ' + literal + "\n}")
    assert (info.value.extra["line"], info.value.extra["column"]) == (3, 8)


@pytest.mark.parametrize("literal, fine", [
    ("1e308", True), ("1.7976931348623157e308", True), ("1e309", False), ("-1e999", False),
    ("1" * 309, True), ("1" * 310, False), ("9" * 5000, False), ("1e-400", True),  # underflow is 0, not an error
    ("0.000001e310", True), ("10e308", False),
])
def test_a_number_must_fit_a_double(literal: str, fine: bool) -> None:
    text = f'{{"x": [{literal}]}}'
    if fine:
        assert parse(text)["x"][0] == json.loads(text)["x"][0]
    else:
        with pytest.raises(GraphSyntaxError, match=r"line 1, column 8: the number .* overflows a double"):
            parse(text)


def test_nesting_at_the_limit_parses_and_one_more_is_refused() -> None:
    assert parse("[" * MAX_DEPTH + "]" * MAX_DEPTH) is not None
    with pytest.raises(GraphSyntaxError, match=rf"line 1, column {MAX_DEPTH + 1}: JSON nested deeper than "
                                               rf"{MAX_DEPTH} levels"):
        parse("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1))


def test_nesting_is_counted_for_objects_and_arrays_alike() -> None:
    text = '{"a": [' * (MAX_DEPTH // 2) + "1" + "]}" * (MAX_DEPTH // 2)
    assert parse(text) is not None
    with pytest.raises(GraphSyntaxError, match="nested deeper"):
        parse("[" + text + "]")


def test_brackets_inside_strings_do_not_count() -> None:
    text = json.dumps({"s": "[" * 10_000 + '\\"{' * 500, "t": ["]" * 300]})
    assert parse(text)["s"].startswith("[[[")


def test_a_100000_level_document_fails_fast_without_recursion_error() -> None:
    with pytest.raises(GraphSyntaxError, match="nested deeper"):
        parse("[" * 100_000 + "]" * 100_000)


def test_parsed_documents_survive_every_recursive_walk_the_project_does() -> None:
    # Why the limit is what it is: deepcopy (Graph.copy) takes two frames a level, json's C
    # encoder one; at MAX_DEPTH both fit under the default recursion limit with room to spare.
    import copy

    doc = parse("[" * MAX_DEPTH + "]" * MAX_DEPTH)
    assert sys.getrecursionlimit() >= 1000
    copy.deepcopy(doc)
    json.dumps(doc)


def test_duplicate_keys_are_still_refused() -> None:
    with pytest.raises(GraphSyntaxError, match="key 'a' appears twice"):
        parse('{"a": 1, "a": 2}')


@pytest.mark.parametrize("text, value", [("3", 3), ("[1, 2.5]", [1, 2.5]), ('"x"', "x"), ("true", True)])
def test_command_line_values_parse_as_json(text: str, value) -> None:
    assert parse_json_value(text, what="--set a.b") == (True, value)


@pytest.mark.parametrize("text", ["bright", "1,2", "[1,", ""])
def test_command_line_values_that_are_not_json_are_strings(text: str) -> None:
    assert parse_json_value(text, what="--set a.b") == (False, None)


@pytest.mark.parametrize("text, message", [("NaN", "NaN is not a JSON number"), ("[1, -Infinity]", "-Infinity"),
                                           ("1e999", "overflows a double"), ("[" * 300, "nests deeper than 256")])
def test_command_line_values_that_are_not_finite_are_refused(text: str, message: str) -> None:
    with pytest.raises(JsonValueError, match=rf"--set a\.b: .*{message}"):
        parse_json_value(text, what="--set a.b")
