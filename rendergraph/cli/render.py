"""``rendergraph render MODEL``: a model file to a picture (or a turntable) in one step, and
``rendergraph looks``: the shipped graphs.

The work is library code: :func:`rendergraph.scene.stage.stage_model` stages the model (up
axis, framing, default rig, ground), :func:`rendergraph.frames.run_frames` runs the frames
through one executor, :func:`rendergraph.animation.write_animation` writes the animated file.
This module only reads the options and says what it wrote.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

from ..errors import RenderGraphError
from .argtypes import count
from .batch import add_batch_options

__all__ = ["add_parsers", "cmd_looks", "cmd_render"]

#: The look ``render`` uses without ``--look``: the seed report's headline (Fig. 4.2).
DEFAULT_LOOK = "deferred"


def _size(text: str) -> tuple[int, int]:
    """``--size`` as argparse's ``type``: ``WxH`` (or one number for a square), each in [1, 16384]."""
    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX*]\s*(\d+))?\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT, e.g. 640x480")
    w, h = int(m.group(1)), int(m.group(2) or m.group(1))
    if not (1 <= w <= 16384 and 1 <= h <= 16384):
        raise argparse.ArgumentTypeError(f"{text}: width and height must be in [1, 16384]")
    return w, h


def _degrees(low: float, high: float):  # noqa: ANN202 - an argparse type
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number of degrees") from None
        if not low <= v <= high:  # also false for NaN
            raise argparse.ArgumentTypeError(f"{text} degrees is outside [{low:g}, {high:g}]")
        return v

    return parse


def _fill(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 < v <= 1.0:
        raise argparse.ArgumentTypeError(f"{text} is outside (0, 1]; e.g. 0.8 fills 80% of the frame")
    return v


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``render`` and ``looks`` to the command line's subcommands."""
    p = sub.add_parser(
        "render", help="render a model file (glTF, OBJ, PLY, STL, OFF, Collada, 3MF) in one step",
        description="Stage a model (up axis, a camera framing it, the default lights, a ground that catches its "
                    "shadow) and render it with a shipped look; --frames N --orbit 360 renders a turntable.")
    p.add_argument("model", help="model file (.glb .gltf .obj .ply .stl .off .dae .zae .3mf), scene .json or "
                                 "builtin:NAME")
    p.add_argument("-o", "--out", metavar="FILE",
                   help="the picture (.png, or .exr for linear colour); with --frames the animation (.gif, or .png "
                        "for an animated PNG) and NAME_000.png... beside it (default: MODEL's name, .png or .gif)")
    p.add_argument("--look", default=DEFAULT_LOOK, metavar="NAME",
                   help=f"a shipped graph (`rendergraph looks`) or a graph file (default: {DEFAULT_LOOK})")
    p.add_argument("--size", type=_size, metavar="WxH", help="image size in pixels (default 512x512)")
    p.add_argument("--frames", type=count("frames", 10000), default=1, metavar="N", help="render N frames (a turntable)")
    p.add_argument("--orbit", type=_degrees(-3600.0, 3600.0), default=None, metavar="DEGREES",
                   help="with --frames: turn the camera this far round the model over the frames (360: a loop)")
    p.add_argument("--azimuth", type=_degrees(-360.0, 360.0), default=None, metavar="DEGREES",
                   help="the view's angle round the vertical axis from the front, toward +X (default 25)")
    p.add_argument("--elevation", type=_degrees(-89.0, 89.0), default=None, metavar="DEGREES",
                   help="the view's angle above the horizon (default 22); with --camera file: raise that camera "
                        "by this much")
    p.add_argument("--up", choices=("y", "z"), default=None,
                   help="the model's up axis (default: what the file declares -- glTF Y, 3MF Z, Collada its "
                        "<up_axis> -- else Y; most STL from CAD are Z)")
    p.add_argument("--camera", choices=("auto", "file"), default=None,
                   help="auto: frame the model (the default for model files, even with a camera of their own); "
                        "file: the file's own camera, when it has one (the default for scene files)")
    p.add_argument("--fill", type=_fill, default=None, metavar="F",
                   help="the share of the frame the model spans with --camera auto (default 0.8)")
    p.add_argument("--ground", action=argparse.BooleanOptionalAction, default=None,
                   help="a ground under the model that catches its shadow (default: on for model files, off for "
                        "scene files)")
    p.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE", dest="overrides",
                   help="override a parameter of the look; VALUE is parsed as JSON when it can be (repeatable)")
    p.add_argument("--missing-textures", choices=("flat", "error"), default=None,
                   help="a texture or MTL library the model names that is missing or unreadable: flat renders the "
                        "flat colour or the default material with one warning (the default for model files), "
                        "error stops")
    p.add_argument("--strict", action="store_true", help="the same as --missing-textures error")
    p.add_argument("--fps", type=float, default=12.0, help="with --frames: frames per second of the animation")
    p.add_argument("--exposure", type=float, default=0.0, metavar="STOPS",
                   help="exposure in stops for a look whose output is linear colour")
    p.add_argument("--cache", metavar="DIR", help="on-disk cache that survives across runs")
    p.add_argument("--watch", action="store_true",
                   help="render again whenever the model, a file it names (MTL, textures, buffers) or the look "
                        "changes (Ctrl-C stops)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress, summary or warnings")
    add_batch_options(p)

    p = sub.add_parser("looks", help="list the shipped graphs (builtin:NAME, render --look NAME)",
                       description="The graphs installed with rendergraph, usable from anywhere as builtin:NAME "
                                   "(rendergraph run builtin:deferred) or as render --look NAME. Pictures of each: "
                                   "docs/gallery.md.")
    p.add_argument("--paths", action="store_true", help="also print where each file is installed")


def _look(name: str):  # noqa: ANN202 - a Graph, imported lazily
    from ..graph import Graph

    if name.lower().endswith(".json") and not name.startswith("builtin:"):
        return Graph.load(name)
    return Graph.load(name if name.startswith("builtin:") else f"builtin:{name}")


def _outputs(args: argparse.Namespace, model: str) -> tuple[Path, str]:
    """The file to write and its kind (``"still"`` or ``"animation"``), checked before rendering."""
    stem = Path(model.removeprefix("builtin:")).stem or "render"
    if args.frames > 1:
        out = Path(args.out or f"{stem}.gif")
        if out.suffix.lower() not in (".gif", ".png"):
            raise RenderGraphError(f"-o {out}: a turntable is written as an animation, .gif or .png (animated PNG)",
                                   hint=f"e.g. -o {out.with_suffix('.gif')}; the frames go beside it as "
                                        f"{out.stem}_000.png ...")
        return out, "animation"
    out = Path(args.out or f"{stem}.png")
    if out.suffix.lower() not in (".png", ".exr"):
        raise RenderGraphError(f"-o {out}: cannot tell the format from {out.suffix or 'a name without a suffix'}",
                               hint="name it .png (sRGB 8-bit) or .exr (linear float)")
    return out, "still"


def cmd_render(args: argparse.Namespace) -> int:
    """``rendergraph render``: once, or (``--watch``) again on every change to a file it read,
    through one executor, so an edit re-runs only what it changes."""
    from ..executor import Executor

    if args.orbit is not None and args.frames == 1:
        raise RenderGraphError("--orbit turns the camera over a turntable's frames, and there is one frame",
                               hint="add --frames N (e.g. --frames 36 --orbit 360), or turn the single view with "
                                    "--azimuth DEGREES")
    if (args.workers or args.scheduler) and args.frames == 1:
        raise RenderGraphError(f"{'--workers' if args.workers else '--scheduler'} runs the frames of a turntable on "
                               "worker processes, and there is one frame",
                               hint="add --frames N (e.g. --frames 36 --orbit 360), or drop the option")
    from .batch import open_batch

    ex = Executor(cache_dir=args.cache)
    with open_batch(args, executor=ex) as batch:  # a cluster stays up across --watch's runs
        if not args.watch:
            _render_once(args, ex, set(), batch)
            return 0
        from .errors import report_error
        from .watch import watch

        def once(files: set[str]) -> None:
            if getattr(args, "warnings", None) is not None:
                args.warnings.forget()  # each run says its own warnings again
            _render_once(args, ex, files, batch)

        return watch(once, always=[] if args.model.startswith("builtin:") else [args.model],
                     on_error=lambda exc: report_error(exc, debug=args.debug),
                     say=None if args.quiet else (lambda text: print(text, file=sys.stderr)))


def _render_once(args: argparse.Namespace, ex, files: set[str], batch) -> None:  # noqa: ANN001 - internal
    """Stage the model, run the look on ``ex`` (the frames of a turntable as a ``batch``,
    here or on workers), write the files; every file read goes into ``files`` (for ``--watch``)."""
    import time

    from ..frames import (
        FrameJob,
        orbit_angles,
        scene_nodes,
        turntable_jobs,
        turntable_overrides,
    )
    from ..scene.framing import DEFAULT_FILL
    from ..scene.stage import DEFAULT_AZIMUTH, stage_model

    t0 = time.perf_counter()
    out, kind = _outputs(args, args.model)
    graph = _look(args.look)
    if graph.source:
        files.add(graph.source)  # a look file being edited renders again too
    nodes = scene_nodes(graph)
    if not nodes:
        raise RenderGraphError(f"look '{args.look}' has no scene node, so it cannot render a model",
                               hint="pick a look from `rendergraph looks`")
    missing = "error" if args.strict else args.missing_textures
    orbit = 360.0 if args.orbit is None else args.orbit
    angles = orbit_angles(args.frames, orbit) if args.frames > 1 else [0.0]
    staging = dict(up=args.up, camera=args.camera, ground=args.ground,
                   fill=DEFAULT_FILL if args.fill is None else args.fill, size=args.size,
                   azimuth_deg=DEFAULT_AZIMUTH if args.azimuth is None else args.azimuth,
                   elevation_deg=args.elevation, orbits_deg=angles, missing_textures=missing)
    # The run's --cache holds the mesh entries too (a worker staging the recipe below uses
    # its own default mesh cache: the client's DiskCache is not sent).
    scene = stage_model(args.model, **staging, mesh_cache=ex.disk)
    files.update(path for path, _ in scene.source_files)
    jobs = turntable_jobs(args.frames, orbit, nodes=nodes) if args.frames > 1 else [FrameJob(0)]
    requested = [str(graph.outputs[0])] if graph.outputs else None
    if kind == "still":
        _render_still(args, graph, scene, jobs[0], ex, out, requested)
    else:
        if not batch.in_process:  # each worker stages the model itself, from the same file
            from ..batch import SceneRecipe

            model = args.model if args.model.startswith("builtin:") else os.path.abspath(args.model)
            frames_scene = SceneRecipe(stage_model, (model,), staging, scene, scene.content_key())
        else:
            frames_scene = scene
        _render_frames(args, graph, frames_scene, jobs, batch, out, requested, turntable_overrides(graph))
    if not args.quiet:
        tris = scene.geometry().n_faces
        print(f"{args.model}: {tris} triangles, look {args.look}, {scene.camera.width}x{scene.camera.height}, "
              f"{len(jobs)} frame{'s' if len(jobs) != 1 else ''} in {time.perf_counter() - t0:.1f} s",
              file=sys.stderr)


def _render_still(args, graph, scene, job, ex, out: Path, requested) -> None:  # noqa: ANN001 - internal
    from ..observers import terminal_progress
    from .output import exr_companions, save_output

    extra = exr_companions(graph, requested) if out.suffix.lower() == ".exr" else []
    outputs = (requested + [str(r) for r in extra]) if extra and requested else requested
    result = ex.run(graph, outputs=outputs, overrides=[*args.overrides, *job.overrides], scene=scene,
                    progress=None if args.quiet else terminal_progress())
    ref = result.plan.requested[0]
    linear = None
    if extra:
        src = result.plan.node(extra[0].node)
        linear = (result.outputs[str(extra[0])], src.output_specs[extra[0].port], str(extra[0]))
    save_output(result.outputs[str(ref)], result.plan.node(ref.node).output_specs[ref.port], out,
                exposure=args.exposure, where=f"output '{ref}'", linear=linear)
    if not args.quiet:
        print(f"wrote {out}", file=sys.stderr)


def _render_frames(args, graph, scene, jobs, batch, out: Path, requested,  # noqa: ANN001 - internal
                   shared: list[str]) -> None:
    """The turntable as one batch (:class:`rendergraph.batch.Batch`): each frame a job, its
    PNG written here as it arrives, the animation once every frame is in."""
    from ..animation import write_animation
    from ..batch import BatchProgress, Job, JobOutcome, raise_for_failures
    from ..buffers import BufferSpec
    from ..imageio import write_png
    from ..preview import display_image
    from ..progress import status_line

    digits = max(3, len(str(len(jobs) - 1)))
    pictures: dict[int, object] = {}
    # The shared shadow maps first, so the look's own --set can still say otherwise.
    batch_jobs = [Job(graph, scene=scene, overrides=(*shared, *args.overrides, *job.overrides),
                      outputs=tuple(requested) if requested else None, label=f"frame {job.index + 1}/{len(jobs)}")
                  for job in jobs]

    def on_done(outcome: JobOutcome) -> str:
        where = "" if outcome.worker == "in-process" else f" on {outcome.worker}"
        if not outcome.ok:
            return f"{outcome.label}{where}: failed: {outcome.error}"
        run = outcome.value
        ref = next(iter(run.outputs))
        spec = run.specs[ref]
        if not isinstance(spec, BufferSpec):
            raise RenderGraphError(f"output '{ref}' of look '{args.look}' is a {spec.describe()}, not an image",
                                   hint="pick a look whose output is an image (`rendergraph looks`)")
        image = display_image(run.outputs[ref], spec, exposure=args.exposure)
        if image.ndim == 2:
            image = image[..., None].repeat(3, axis=2)
        image = image[..., :3]
        frame = out.with_name(f"{out.stem}_{jobs[outcome.index].index:0{digits}d}.png")
        write_png(frame, image)
        pictures[outcome.index] = image
        return f"{outcome.label}{where}: {run.summary()} -> {frame}"

    say = None if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    line = None if args.quiet else status_line()
    progress = BatchProgress(line, len(batch_jobs), name="frame", log=say)
    try:
        outcomes = batch.run(batch_jobs, progress=progress, on_done=on_done)
    finally:
        progress.close()
        if line is not None:
            line.close()
    raise_for_failures(outcomes, name="frame")
    write_animation(out, [pictures[i] for i in range(len(jobs))], fps=args.fps)
    if not args.quiet:
        print(f"wrote {out} ({len(pictures)} frames)", file=sys.stderr)


def cmd_looks(args: argparse.Namespace) -> int:
    from ..looks import looks

    items = looks()
    width = max(len(item.name) for item in items)
    for item in items:
        line = f"{item.name:<{width}}  {item.summary}"
        print(line if not args.paths else f"{line}\n{'':<{width}}  {item.path}")
    print(f"\nuse as builtin:NAME (rendergraph run builtin:{DEFAULT_LOOK}) or rendergraph render MODEL --look NAME; "
          "pictures of each: docs/gallery.md", file=sys.stderr)
    return 0
