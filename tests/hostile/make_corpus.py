"""Write the hostile-input corpus to a folder, to look at the files or feed them to the CLI by hand.

    python tests/hostile/make_corpus.py /tmp/corpus
    rendergraph run /tmp/corpus/tiny.json --scene /tmp/corpus/obj-utf16-bom/u16.obj -o out.png

One folder per case (named by its id) holding its files; ``cases.json`` lists each case's
main file, outcome class (rendered / error / repaired), the message pattern it must match and
the command-line arguments it is run with.  The tests build the same files in ``tmp_path``
(``test_corpus.py``); nothing here is needed to run them.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hostile.corpus import TINY_GRAPH, all_cases  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="folder to write (created)")
    args = parser.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "tiny.json").write_text(json.dumps(TINY_GRAPH, indent=1) + "\n")
    index = []
    for case in all_cases():
        main_file = case.write(out / case.id)
        command = (["rendergraph", "run", str(main_file)] if case.kind == "graph" else
                   ["rendergraph", "run", str(out / "tiny.json"), "--scene", str(main_file)]) + list(case.args)
        index.append({"id": case.id, "file": str(main_file.relative_to(out)), "outcome": case.outcome,
                      "expect": case.expect, "command": command})
    (out / "cases.json").write_text(json.dumps(index, indent=1) + "\n")
    counts = Counter(c["outcome"] for c in index)
    print(f"wrote {len(index)} cases to {out} ({', '.join(f'{n} {k}' for k, n in sorted(counts.items()))})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
