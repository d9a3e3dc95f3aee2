"""The ``rendergraph`` command line.

Every user error is a :class:`~rendergraph.errors.RenderGraphError`: it is printed as one
paragraph without a traceback and the command exits with status 2 (``--debug`` shows the
traceback).  An unexpected exception exits with status 1.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import RenderGraphError
from ..fileerrors import check_file_target, is_stdout_error
from ..warn import WarningPrinter
from .batch import add_batch_options
from .batch import add_parsers as _add_batch
from .errors import USER_ERRORS, report_error
from .render import add_parsers as _add_render_and_looks
from .terminal import warnings_above

if TYPE_CHECKING:
    from ..executor import Executor


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="validate and run a graph",
                       description="Validate, prune, schedule and run a graph file.")
    p.add_argument("graph", help="graph JSON file, or builtin:NAME for a shipped one (`rendergraph looks`)")
    p.add_argument("-o", "--out", metavar="FILE",
                   help="write the first requested output (PNG: sRGB 8-bit; EXR: linear float)")
    p.add_argument("--output", action="append", default=[], metavar="NODE.PORT",
                   help="request this output instead of the graph's own (repeatable)")
    p.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE", dest="overrides",
                   help="override a parameter; VALUE is parsed as JSON when it can be (repeatable)")
    p.add_argument("--scene", metavar="FILE", help="render this scene instead of the graph's (file or builtin:NAME)")
    p.add_argument("--dump", metavar="DIR", help="write each executed node's outputs as DIR/<node>.exr")
    p.add_argument("--dump-nodes", metavar="A,B", help="with --dump or --dump-file: only these nodes")
    p.add_argument("--dump-file", metavar="FILE.exr", help="write every dumped node into one multi-layer EXR")
    p.add_argument("--dump-precision", default="auto", choices=("auto", "half", "float"),
                   help="auto: half for colour, albedo, normals, AO and masks, float for the rest (default)")
    p.add_argument("--cache", metavar="DIR", help="on-disk cache that survives across runs")
    p.add_argument("--report", metavar="FILE.json|FILE.html",
                   help="write the run report (with per-node peak memory): .json for the JSON report, .html for a "
                        "self-contained page with the graph, every output's thumbnail and statistics, the warnings "
                        "and the scene")
    p.add_argument("--exposure", type=_exposure, default=0.0, metavar="STOPS",
                   help=f"exposure in stops for -o PNG of a linear colour, in [{_EXPOSURE[0]:g}, {_EXPOSURE[1]:g}]")
    p.add_argument("--watch", action="store_true",
                   help="run again whenever the graph, the scene or any file they read changes (Ctrl-C stops)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress, summary or warnings")


#: --exposure bounds, the tonemap pass's own: 2**20 brightens a million times, plenty for any
#: linear image, while 2**1024 overflows and NaN or inf stops make an all-black or all-white PNG.
_EXPOSURE = (-20.0, 20.0)


def _exposure(text: str) -> float:
    """``--exposure`` as argparse's ``type``: a finite number of stops in :data:`_EXPOSURE`."""
    try:
        stops = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of stops") from None
    if not (_EXPOSURE[0] <= stops <= _EXPOSURE[1]):  # also false for NaN
        raise argparse.ArgumentTypeError(f"{text} stops is outside [{_EXPOSURE[0]:g}, {_EXPOSURE[1]:g}]; "
                                         "e.g. --exposure 1 doubles the brightness")
    return stops


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rendergraph", description="A CPU render graph with typed, pluggable passes.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_run(sub)
    _add_render_and_looks(sub)
    p = sub.add_parser("passes", help="list the registered passes, or describe one")
    p.add_argument("name", nargs="?", help="a pass name")
    p.add_argument("--markdown", action="store_true", help="the built-in passes as Markdown (docs/passes.md)")
    p = sub.add_parser("validate", help="check a graph without running it")
    p.add_argument("graph")
    p.add_argument("--output", action="append", default=[], metavar="NODE.PORT")
    p = sub.add_parser("show", help="draw a graph as Graphviz DOT (SVG/PNG when `dot` is installed)")
    p.add_argument("graph")
    p.add_argument("-o", "--out", metavar="FILE", help=".dot, .svg or .png (default: print DOT)")
    p.add_argument("--output", action="append", default=[], metavar="NODE.PORT")
    p = sub.add_parser("inspect", help="print an EXR file's channels and statistics")
    p.add_argument("file")
    p.add_argument("--png", metavar="OUT.png", help="write a preview of one channel")
    p.add_argument("--channel", help="the channel for --png (default: the first)")
    p.add_argument("--matte", metavar="NAME", help="with --png: the Cryptomatte matte of this object or material")
    p = sub.add_parser("compare", help="error metrics between two EXR files (e.g. SSAO vs ray-traced AO)")
    p.add_argument("test", help="EXR under test")
    p.add_argument("reference", help="reference EXR")
    p.add_argument("--channel", action="append", default=[], metavar="PORT[.C]",
                   help="compare this port (e.g. ao) or channel (e.g. ao.Y); default: the ports both files share")
    p.add_argument("--mask", metavar="FILE.exr:CHANNEL", help="compare only where this channel is non-zero")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p = sub.add_parser("sweep", help="time a quality knob's settings and measure their error against a reference")
    p.add_argument("graph")
    p.add_argument("--vary", action="append", required=True, metavar="NODE.PARAM=V1,V2,...",
                   help="values to sweep (repeat for a cartesian product)")
    p.add_argument("--reference", required=True, metavar="REF_GRAPH", help="graph computing the reference")
    p.add_argument("--compare", required=True, metavar="NODE.PORT", help="output of GRAPH to compare")
    p.add_argument("--reference-port", metavar="NODE.PORT", help="output of REF_GRAPH (default: --compare)")
    p.add_argument("--mask", metavar="NODE.PORT", help="compare only where this output of GRAPH is non-zero")
    p.add_argument("--set", action="append", default=[], dest="overrides", metavar="NODE.PARAM=VALUE",
                   help="fixed override for both graphs")
    p.add_argument("--repeat", type=int, default=3, help="timed runs per setting (median)")
    p.add_argument("-o", "--out", default="sweep", metavar="DIR", help="where sweep.csv/.md/.png go")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress, per-setting lines or warnings")
    add_batch_options(p, cache=True)
    _add_batch(sub)
    p = sub.add_parser("bake-normals", help="bake a normal-map PNG of a scene or mesh from its depth (seed method)")
    p.add_argument("scene", help="scene .json, mesh file, .gltf/.glb or builtin:NAME")
    p.add_argument("-o", "--out", required=True, metavar="OUT.png")
    p.add_argument("--resolution", type=int, metavar="W", help="width in pixels (height keeps the aspect)")
    p.add_argument("--mode", default="one_sided", choices=("central", "one_sided", "sobel"))
    p.add_argument("--depth-png", metavar="DEPTH.png", help="also write the depth map")
    p = sub.add_parser("schema", help="print or write the JSON Schema of graph files")
    p.add_argument("-o", "--out", metavar="FILE")
    p.add_argument("--builtin", action="store_true", help="only the built-in passes (as in docs/graph.schema.json)")
    _debug_after_the_command(parser)
    return parser


def _debug_after_the_command(parser: argparse.ArgumentParser) -> None:
    """``--debug`` after the subcommand too (``rendergraph run g.json --debug``): every
    subcommand gets the flag, defaulting to "not given" so it never undoes one given before."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in {id(p): p for p in action.choices.values()}.values():
                sub.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                                 help="show tracebacks")


def main(argv: Sequence[str] | None = None) -> int:
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        with WarningPrinter(quiet=getattr(args, "quiet", False)) as printer:
            args.warnings = printer
            status = _dispatch(args)
            sys.stdout.flush()  # a full or closed stdout is reported here, not at interpreter exit
            return status
    except BrokenPipeError:
        # The reader went away (`rendergraph passes | head`): not an error of ours. Point
        # stdout at /dev/null so the interpreter's final flush does not complain again.
        _silence_stdout()
        return 0
    except USER_ERRORS as exc:  # OSError among them: a file the command writes, or stdout itself
        status = report_error(exc, debug=args.debug)
        if isinstance(exc, OSError) and is_stdout_error(exc):
            _silence_stdout()  # what is still buffered for it would fail again at exit
        return status
    except KeyboardInterrupt:
        print("rendergraph: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - last-resort report for bugs
        return report_error(exc, debug=args.debug)


def _silence_stdout() -> None:
    """Point stdout at /dev/null, dropping what is buffered, so nothing fails again at exit."""
    import os

    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "run":
        return _cmd_run(args)
    if args.command in ("render", "looks"):
        from .render import cmd_looks, cmd_render

        return cmd_render(args) if args.command == "render" else cmd_looks(args)
    if args.command == "passes":
        return _cmd_passes(args)
    if args.command == "validate":
        return _cmd_validate(args)
    if args.command == "show":
        return _cmd_show(args)
    if args.command == "inspect":
        return _cmd_inspect(args)
    if args.command == "schema":
        return _cmd_schema(args)
    if args.command == "bake-normals":
        from .bake import bake_normal_map

        bake_normal_map(args.scene, args.out, args.resolution, mode=args.mode, depth_png=args.depth_png)
        print(f"wrote {args.out}", file=sys.stderr)
        return 0
    if args.command == "compare":
        return _cmd_compare(args)
    if args.command == "sweep":
        return _cmd_sweep(args)
    if args.command == "batch":
        from .batch import cmd_batch

        return cmd_batch(args)
    raise AssertionError(args.command)


def _cmd_run(args: argparse.Namespace) -> int:
    from ..executor import Executor

    ex = Executor(cache_dir=args.cache, measure_memory=bool(args.report))
    if not args.watch:
        _run_graph(args, ex, set())
        return 0
    from .watch import watch

    def once(files: set[str]) -> None:
        if getattr(args, "warnings", None) is not None:
            args.warnings.forget()  # each run says its own warnings again
        _run_graph(args, ex, files)

    return watch(once,
                 always=[args.graph] + ([args.scene] if args.scene and not args.scene.startswith("builtin:") else []),
                 on_error=lambda exc: report_error(exc, debug=args.debug), say=None if args.quiet else _to_stderr)


def _run_graph(args: argparse.Namespace, ex: Executor, files: set[str]) -> None:
    """One ``run``: load the graph, run it on ``ex``, write ``-o``, the report and the summary;
    every file read goes into ``files`` as it is known (for ``--watch``)."""
    from ..executor import terminal_progress, write_report
    from ..graph import Graph
    from .compiling import compile_notice
    from .output import exr_companions, save_output
    from .watch import FilesObserver

    files.add(args.graph)
    html_report = _report_observer(args.report)
    for target in (args.out, args.report):
        if target:
            check_file_target(target)  # a directory there, or a file in a parent's place: said before the run
    graph = Graph.load(args.graph)
    dump_nodes = [n for n in args.dump_nodes.split(",") if n] if args.dump_nodes else None
    if dump_nodes is not None and args.dump is None and args.dump_file is None:
        raise RenderGraphError("--dump-nodes needs --dump DIR or --dump-file FILE.exr", hint="add --dump DIR")
    requested = args.output or [str(r) for r in graph.outputs]
    extra = exr_companions(graph, requested) if args.out and args.out.lower().endswith(".exr") else []
    progress = None if args.quiet else terminal_progress()
    notice = None if progress is None else progress.line.messages  # a terminal only, like the progress
    with warnings_above(args, progress.line if progress is not None else None), compile_notice(notice):
        result = ex.run(graph, outputs=(requested + [str(r) for r in extra]) if extra else args.output or None,
                        overrides=args.overrides, scene=args.scene, dump_dir=args.dump, dump_nodes=dump_nodes,
                        dump_file=args.dump_file, dump_precision=args.dump_precision, progress=progress,
                        observers=[FilesObserver(files)] + ([html_report] if html_report is not None else []))
    for msg in result.cache_events:  # each was also issued as a CacheWarning: shown once
        args.warnings.note(msg)
    if args.out:
        ref = result.plan.requested[0]
        node = result.plan.node(ref.node)
        linear = None
        if extra:
            src = result.plan.node(extra[0].node)
            linear = (result.outputs[str(extra[0])], src.output_specs[extra[0].port], str(extra[0]))
        save_output(result.outputs[str(ref)], node.output_specs[ref.port], args.out, exposure=args.exposure,
                    where=f"output '{ref}'", linear=linear)
    if html_report is not None:
        html_report.write(args.report)
    elif args.report:
        write_report(result, args.report)
    if not args.quiet:
        counts = {}
        for n in result.nodes:
            counts[n.status] = counts.get(n.status, 0) + 1
        summary = ", ".join(f"{v} {k}" for k, v in counts.items())
        print(f"{graph.source}: {summary} in {result.seconds * 1e3:.1f} ms", file=sys.stderr)
        if args.out:
            print(f"wrote {args.out}", file=sys.stderr)
        if result.dumped:
            print(f"dumped to {args.dump_file}" if args.dump_file else
                  f"dumped {len(result.dumped)} file(s) to {args.dump}", file=sys.stderr)


def _report_observer(path: str | None):  # noqa: ANN202 - HtmlReport | None, imported lazily
    """The observer an HTML report needs, chosen by the suffix of ``--report`` (checked before
    the run, not after it): ``.html``/``.htm`` an :class:`~rendergraph.htmlreport.HtmlReport`,
    ``.json`` none (the JSON report comes from the result)."""
    if not path:
        return None
    suffix = Path(path).suffix.lower()
    if suffix in (".html", ".htm"):
        from ..htmlreport import HtmlReport

        return HtmlReport()
    if suffix != ".json":
        raise RenderGraphError(f"--report {path}: cannot tell the format from {suffix or 'a name without a suffix'}",
                               hint="name the report FILE.json (JSON) or FILE.html (a page to open in a browser)")
    return None


def _cmd_passes(args: argparse.Namespace) -> int:
    from ..describe import pass_detail, pass_summary, passes_markdown
    from ..registry import all_passes, get_pass

    if args.markdown:
        from ..schema import builtin_passes

        sys.stdout.write(passes_markdown(builtin_passes()))
        return 0
    if args.name:
        print(pass_detail(get_pass(args.name)))
        return 0
    for cls in all_passes().values():
        print(pass_summary(cls))
        print()
    return 0


def _load_plan(args: argparse.Namespace):  # noqa: ANN202 - internal
    from ..compile import compile_graph
    from ..graph import Graph

    return compile_graph(Graph.load(args.graph), outputs=args.output or None)


def _cmd_validate(args: argparse.Namespace) -> int:
    plan = _load_plan(args)
    print(f"{args.graph}: ok; {len(plan.order)} node(s) to run in order {' -> '.join(n.id for n in plan.order)}"
          + (f"; pruned: {', '.join(plan.pruned)}" if plan.pruned else ""))
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from ..dot import plan_to_dot, write_picture

    text = plan_to_dot(_load_plan(args))
    if not args.out:
        sys.stdout.write(text)
        return 0
    for p in write_picture(text, args.out):
        print(f"wrote {p}", file=sys.stderr)
    return 0


def _cmd_inspect(args: argparse.Namespace) -> int:
    from ..exr import read_exr_parts
    from ..imageio import preview_channel, write_png
    from .inspect import format_file, matte_of

    parts = read_exr_parts(args.file)
    print(format_file(parts, args.file))
    if args.png:
        if args.matte:
            picture, what = matte_of(parts, args.matte, args.file), f"matte '{args.matte}'"
            write_png(args.png, picture)
        else:
            channels = {n: a for part in parts for n, a in part.channels.items()}
            names = list(channels)
            name = args.channel or names[0]
            if name not in channels:
                import difflib

                close = difflib.get_close_matches(name, names, n=1)
                raise RenderGraphError(f"{args.file} has no channel '{name}'", file=None,
                                       hint=f"did you mean '{close[0]}'?" if close else f"channels: {', '.join(names)}")
            write_png(args.png, preview_channel(channels[name]))
            what = name
        print(f"wrote {args.png} ({what})", file=sys.stderr)
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    import numpy as np

    from ..dump import read_dump
    from ..render.metrics import compare_buffers
    from ..resources import known_resources
    from .sweep import kind_of

    specs_a, values_a, _ = read_dump(args.test, known_resources())
    specs_b, values_b, _ = read_dump(args.reference, known_resources())
    wanted = args.channel or [p for p in values_a if p in values_b and isinstance(values_a[p], np.ndarray)]
    if not wanted:
        raise RenderGraphError(f"{args.test} and {args.reference} share no buffer", hint="name one with --channel")
    mask = None
    if args.mask:
        mfile, _, mchan = args.mask.rpartition(":")
        from ..exr import read_exr

        mimg = read_exr(mfile)
        if mchan not in mimg.channels:
            raise RenderGraphError(f"{mfile} has no channel '{mchan}'", hint=f"channels: {', '.join(mimg.channels)}")
        mask = mimg.channels[mchan] != 0
    rows = []
    for item in wanted:
        port, _, chan = item.partition(".")
        for name, values in ((args.test, values_a), (args.reference, values_b)):
            if port not in values:
                raise RenderGraphError(f"{name} has no buffer '{port}'", hint=f"it has: {', '.join(values)}")
        a, b = values_a[port], values_b[port]
        if chan:
            names = specs_a[port].channel_names(port)
            if item not in names:
                raise RenderGraphError(f"'{port}' has no channel '{item}'", hint=f"channels: {', '.join(names)}")
            k = names.index(item)
            a, b = a[..., k:k + 1], b[..., k:k + 1]
        if a.shape != b.shape:
            raise RenderGraphError(f"'{item}' is {a.shape[:2]} in {args.test} but {b.shape[:2]} in {args.reference}",
                                   hint="compare buffers rendered at the same resolution")
        m = compare_buffers(a, b, kind=kind_of(specs_a[port]), mask=mask)
        rows.append({"buffer": item, **m})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for row in rows:
        extra = ""
        if row["kind"] == "visibility":
            extra = (f"  misclassified {row['misclassified']:.4%} (false shadow/acne {row['false_shadow']:.4%}, "
                     f"false lit/leaks {row['false_lit']:.4%})")
        print(f"{row['buffer']:<16} n={row['n']:<8} rmse={row['rmse']:.6g}  bias={row['mean_bias']:+.6g}  "
              f"max={row['max_error']:.6g}{extra}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ..batch import raise_for_failures
    from ..graph import Graph
    from ..progress import status_line
    from .batch import open_batch
    from .sweep import sweep, write_outputs

    line = None if args.quiet else status_line()
    with open_batch(args) as batch, line if line is not None else contextlib.nullcontext(), \
            warnings_above(args, line):
        result = sweep(Graph.load(args.graph), args.vary, Graph.load(args.reference), args.compare,
                       reference_port=args.reference_port, mask=args.mask, overrides=args.overrides,
                       repeat=args.repeat, status=line, log=None if args.quiet else _to_stderr, batch=batch,
                       raise_failures=False)
    if result.rows:
        sys.stdout.write(result.to_markdown())
        for path in write_outputs(result, args.out):
            print(f"wrote {path}", file=sys.stderr)
    raise_for_failures(result.failures, name="setting")
    return 0


def _to_stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _cmd_schema(args: argparse.Namespace) -> int:
    from ..schema import builtin_passes, graph_schema

    text = json.dumps(graph_schema(builtin_passes() if args.builtin else None), indent=2) + "\n"
    if args.out:
        from ..atomic import atomic_write

        with atomic_write(Path(args.out), "w") as fh:
            fh.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
