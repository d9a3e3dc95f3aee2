"""Every corpus case through ``rendergraph run``, in-process, asserting its outcome class.

Rule: a hostile file or value ends in one of three ways -- rendered; a clean exit 2 with one
line naming the file and the problem; or a documented repair with exactly one warning.  Never
exit 1, a traceback, a hang, or exit 0 with nothing drawn.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from .conftest import check_outcome, run_cli
from .corpus import all_cases

CASES = all_cases()


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_case(case, tmp_path: Path, tiny_graph: Path) -> None:
    path = case.write(tmp_path / "in")
    image = tmp_path / "out.png"
    if case.kind == "graph":
        outcome = run_cli("run", path, "-o", image, *case.args)
    else:
        outcome = run_cli("run", tiny_graph, "--scene", path, "-o", image, *case.args)
    check_outcome(case, outcome, image)
