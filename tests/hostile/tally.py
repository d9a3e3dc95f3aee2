"""The hostile suite's cases counted by input kind and outcome class.

    python -m tests.hostile.tally

Outcome classes (``corpus.py``): ``rendered`` (exit 0, no warning, a real result),
``error`` (exit 2 or a RenderGraphError: one line naming the file, or the option or
parameter, and the problem) and ``repaired`` (exit 0 with exactly one warning naming the
file and the documented repair).  Property tests are counted apart, by their examples: each
example must end as ``rendered`` or ``error`` (or, for cache entries, ``rendered`` with at
most a warning), which the test checks, not which class it is.
"""

from __future__ import annotations

from collections import Counter

from . import corpus, test_cache_entries, test_exr_dumps, test_params, test_paths

#: test_processes.py, by hand: (case, outcome) -- each asserts its class.
PROCESS_CASES = [
    ("killed mid cache entry, next run", corpus.RENDERED),
    ("killed before the entry's rename, next run", corpus.RENDERED),
    ("killed before a dump's rename, old dump kept", corpus.RENDERED),
    ("killed at a random moment (seed 1), next run", corpus.RENDERED),
    ("killed at a random moment (seed 2), next run", corpus.RENDERED),
    ("killed at a random moment (seed 3), next run", corpus.RENDERED),
    ("two processes on one cache", corpus.RENDERED),
    ("ulimit -f: a cache entry too large", corpus.REPAIRED),
    ("ulimit -f: a dump too large", corpus.ERROR),
    ("read-only cache with one corrupt entry", corpus.REPAIRED),
    ("read-only empty cache", corpus.REPAIRED),
]


def tally() -> dict[str, Counter[str]]:
    out: dict[str, Counter[str]] = {}
    kinds = {"obj": "meshes", "stl": "meshes", "ply": "meshes", "off": "meshes", "gltf": "glTF files",
             "glb": "glTF files", "scene": "scene files", "graph": "graph files", "set": "parameters (--set)",
             "exposure": "parameters (--set)"}
    for case in corpus.all_cases():
        kind = kinds.get(case.id.split("-")[0], "other files")
        out.setdefault(kind, Counter())[case.outcome] += 1
    ranges = out.setdefault("parameters (range ends)", Counter())
    for name, pname, value, inside in test_params.CASES:
        scene_dependent = not isinstance(value, list) and (name, pname, value) in test_params.SCENE_DEPENDENT
        ranges[corpus.RENDERED if inside and not scene_dependent else corpus.ERROR] += 1
    ranges[corpus.ERROR] += len(test_params.LARGEST)
    cache = out.setdefault("cache entries and directories", Counter())
    for c in test_cache_entries.CASES:
        cache[c.outcome] += 1
    dumps = out.setdefault("EXR dumps (per reader)", Counter())
    for case, reader in test_exr_dumps.ITEMS:
        dumps[case.outcome_for(reader)] += 1
    paths = out.setdefault("paths", Counter())
    for p in test_paths.CASES:
        paths[p.outcome] += 1
    paths[corpus.ERROR] += 2  # stdout is /dev/full: passes, schema
    paths[corpus.RENDERED] += 1  # a closed pipe
    procs = out.setdefault("kills, concurrency, real limits", Counter())
    for _, outcome in PROCESS_CASES:
        procs[outcome] += 1
    return out


def main() -> None:
    table = tally()
    classes = (corpus.RENDERED, corpus.ERROR, corpus.REPAIRED)
    print(f"| inputs | {' | '.join(classes)} | total |")
    print("| --- |" + " --- |" * (len(classes) + 1))
    totals: Counter[str] = Counter()
    for kind, counts in table.items():
        totals.update(counts)
        print(f"| {kind} | {' | '.join(str(counts[c]) for c in classes)} | {sum(counts.values())} |")
    print(f"| all | {' | '.join(str(totals[c]) for c in classes)} | {sum(totals.values())} |")


if __name__ == "__main__":
    main()
