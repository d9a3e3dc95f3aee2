"""How much memory a run will need, estimated before anything runs, and how much there is.

A frame of W x H pixels at supersampling S holds, per buffer, ``W*S * H*S * channels *
itemsize`` bytes; a deferred renderer holds a dozen such buffers at once, so at the
documented maximum (16384 x 16384) a G-buffer alone is tens of gigabytes.  Rather than run
for a minute and die of ``MemoryError``, the executor estimates the run's peak from the plan
(:func:`estimate_plan`) after the keys are planned -- sources have loaded their scenes, so
every frame size is known -- and before any pass runs, compares it with the memory available
(:func:`available_memory`), and refuses with the estimate and the fix
(:class:`MemoryEstimateError`).

**The model.**  Each node's output frames come from its pass
(:meth:`Pass.output_frames <rendergraph.passdef.Pass.output_frames>`: the ``scene`` gives its
camera's supersampled resolution, ``resolve`` divides by its factor, a shadow map is
``resolution`` square, by default an output has the largest frame of its buffer inputs).  A
buffer's bytes are its frame's pixels times ``channels * itemsize`` (from its spec), a
resource's its frame's pixels times its spec's ``bytes_per_pixel``
(:meth:`Pass.output_bytes <rendergraph.passdef.Pass.output_bytes>` may say otherwise).  While a
node runs it also needs ``working_bytes_per_pixel`` times its largest output frame (the
rasterizer's depth, triangle and barycentric buffers; measured, per pass, by
``benchmarks/memory_estimate.py``).  The run is then simulated in schedule order as the
executor runs it: a node's outputs stay until their last consumer has run (requested outputs
to the end), and the memory cache may keep up to its budget of what was released.  The peak
over the nodes, plus :data:`BASE_BYTES` of slack, is the estimate.  What it leaves out: the scene itself (already loaded when
the estimate is made, so already out of the available memory), dump files being written, and
Python's and numba's own overhead (tens of megabytes).

**Available memory** is the smallest of: ``MemAvailable`` in ``/proc/meminfo`` (else free
physical pages from ``os.sysconf``), what the process's cgroup (a container's memory limit)
leaves, and what ``RLIMIT_AS`` / ``RLIMIT_DATA`` (``ulimit -v`` / ``-d``) leave of the
address space.  A budget set by the user replaces it: ``Executor(memory_limit=...)``, or
the environment variable :data:`LIMIT_VARIABLE` (bytes, or with a suffix: ``8G``, ``512M``;
``0`` or ``off`` switches the check off).
"""

from __future__ import annotations

import os
import re
import resource
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .buffers import BufferSpec
from .errors import RenderGraphError
from .graph import PortRef

if TYPE_CHECKING:
    from .compile import Plan

__all__ = ["LIMIT_VARIABLE", "FIX", "MemoryEstimate", "MemoryEstimateError", "NodeFootprint", "available_memory",
           "check_memory", "exceeds", "estimate_plan", "format_bytes", "parse_bytes"]

#: The environment variable that sets the memory budget of every run.
LIMIT_VARIABLE = "RENDERGRAPH_MEMORY_LIMIT"
#: What to do when a frame does not fit.
FIX = "lower the size or supersampling, or let it render in screen tiles (docs/performance.md#tiles)"
#: Below this estimate no run is refused, and available memory is not even looked up.
NEGLIGIBLE = 256 << 20
#: Added to every estimate: the allocator's slack (freed temporaries smaller than glibc's
#: largest mmap threshold, 32 MB, may stay resident) and what the interpreter and numba
#: allocate besides the buffers.
BASE_BYTES = 64 << 20

Frame = tuple[int, int]


class MemoryEstimateError(RenderGraphError, MemoryError):
    """A run's estimated peak memory exceeds the memory available (raised before it runs).

    Attributes:
        estimate: the :class:`MemoryEstimate`.
        available: the bytes available, and ``source``: where that figure came from.
    """


@dataclass(frozen=True)
class NodeFootprint:
    """One node in the estimate: its largest output frame, its outputs' and its working bytes,
    and the resident total while it runs."""

    node: str
    pass_name: str
    frame: Frame | None
    output_bytes: int
    working_bytes: int
    peak_bytes: int


@dataclass(frozen=True)
class MemoryEstimate:
    """The estimated peak of a run (see the module docstring).

    Attributes:
        peak_bytes: the largest resident total over the nodes.
        peak_node: the node running at that peak.
        nodes: every node's :class:`NodeFootprint`, in schedule order.
        unknown: nodes whose output frames could not be told (not counted).
    """

    peak_bytes: int
    peak_node: str | None
    nodes: list[NodeFootprint] = field(default_factory=list)
    unknown: list[str] = field(default_factory=list)

    def node(self, node_id: str) -> NodeFootprint:
        return next(n for n in self.nodes if n.node == node_id)

    def describe(self) -> str:
        """One sentence: the peak, and what it is made of at that moment."""
        if self.peak_node is None:
            return "no frame to estimate"
        at = self.node(self.peak_node)
        frame = f" at {at.frame[1]}x{at.frame[0]} pixels" if at.frame else ""
        work = f" and {format_bytes(at.working_bytes)} of working memory" if at.working_bytes else ""
        return (f"about {format_bytes(self.peak_bytes)} at its peak, while node '{at.node}' ({at.pass_name}) runs"
                f"{frame}: {format_bytes(at.output_bytes)} of outputs{work}, besides the buffers still held")


def format_bytes(n: float) -> str:
    """``1.5 GB``, ``512 MB``, ``12 kB`` (powers of 1000, as ``free -h --si`` prints)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if abs(n) >= size:
            return f"{n / size:.1f} {unit}"
    return f"{int(n)} bytes"


_SUFFIX = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}


def parse_bytes(text: str) -> int | None:
    """``"8G"`` -> 8 GiB, ``"512m"``, ``"1e9"``, ``"2.5GB"``; ``"0"``, ``"off"`` or ``""`` -> ``None``
    (no limit).  Raises :class:`ValueError` for anything else."""
    t = text.strip().lower()
    if t in ("", "0", "off", "none", "no"):
        return None
    m = re.fullmatch(r"(\d+(?:\.\d*)?(?:e\d+)?)\s*([kmgt]?)(?:i?b)?", t)
    if m is None:
        raise ValueError(f"not a size: {text!r} (give bytes, or a number with k, M, G or T)")
    return int(float(m.group(1)) * _SUFFIX[m.group(2)])


# -- the estimate --------------------------------------------------------------------------------


def estimate_plan(plan: Plan, instances: Mapping[str, Any], *, cache_bytes: int = 0) -> MemoryEstimate:
    """The estimated peak of running ``plan`` (every node, as if nothing were cached).

    Args:
        plan: the plan after data pruning.
        instances: node id -> its pass instance (sources have loaded what they read).
        cache_bytes: the memory cache's budget: how much of what was released it may keep.
    """
    frames: dict[PortRef, Frame | None] = {}
    sizes: dict[PortRef, int] = {}
    requested = set(plan.requested)
    live = 0  # bytes of outputs held for a consumer (or requested)
    released = 0  # bytes produced and released since (the memory cache may keep them)
    peak, peak_node = 0, None
    footprints, unknown = [], []
    early: dict[PortRef, Any] = {}
    for n in plan.order:
        inst = instances[n.id]
        given = {port: frames.get(ref) for port, ref in n.inputs.items()}
        known = {}
        for port, ref in n.inputs.items():
            if ref not in early and instances[ref.node].is_source:
                early[ref] = instances[ref.node].early_output(ref.port)
            if early.get(ref) is not None:
                known[port] = early[ref]
        out_frames = dict(inst.output_frames(given))
        demanded = sorted(n.demanded)
        out_bytes = 0
        largest: Frame | None = None
        for port in demanded:
            frame = out_frames.get(port)
            ref = PortRef(n.id, port)
            frames[ref] = frame
            nbytes = int(inst.output_bytes(port, n.output_specs[port], frame))
            sizes[ref] = nbytes
            out_bytes += nbytes
            if frame is not None and (largest is None or frame[0] * frame[1] > largest[0] * largest[1]):
                largest = frame
        if demanded and largest is None and any(isinstance(n.output_specs[p], BufferSpec) for p in demanded):
            unknown.append(n.id)
        working = int(inst.working_bytes(largest, known))
        resident = BASE_BYTES + live + min(cache_bytes, released) + out_bytes + working
        footprints.append(NodeFootprint(n.id, n.pass_cls.name, largest, out_bytes, working, resident))
        if resident > peak:
            peak, peak_node = resident, n.id
        live += out_bytes
        for ref in n.inputs.values():  # what the executor releases after this node
            if plan.last_use.get(ref) == n.id and ref not in requested:
                live -= sizes.get(ref, 0)
                released += sizes.get(ref, 0)
        for port in demanded:
            ref = PortRef(n.id, port)
            if ref not in requested and ref not in plan.last_use:
                live -= sizes[ref]
                released += sizes[ref]
    return MemoryEstimate(peak, peak_node, footprints, unknown)


# -- what is available ---------------------------------------------------------------------------


def _meminfo_available(path: str = "/proc/meminfo") -> int | None:
    try:
        text = Path(path).read_text()
    except OSError:
        return None
    m = re.search(r"^MemAvailable:\s+(\d+)\s*kB", text, re.M)
    return int(m.group(1)) * 1024 if m else None


def _sysconf_available() -> int | None:
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _cgroup_available() -> int | None:
    """What the process's cgroup (v2, else v1) leaves: its limit minus its usage."""
    try:
        lines = Path("/proc/self/cgroup").read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        hierarchy, _, rest = line.partition(":")
        controllers, _, rel = rest.partition(":")
        if hierarchy == "0" and controllers == "":  # v2
            base = Path("/sys/fs/cgroup") / rel.lstrip("/")
            limit, usage = _read_int(base / "memory.max"), _read_int(base / "memory.current")
        elif "memory" in controllers.split(","):  # v1
            base = Path("/sys/fs/cgroup/memory") / rel.lstrip("/")
            limit, usage = _read_int(base / "memory.limit_in_bytes"), _read_int(base / "memory.usage_in_bytes")
            if limit is not None and limit >= 1 << 60:  # v1's "no limit"
                limit = None
        else:
            continue
        if limit is not None:
            return max(0, limit - (usage or 0))
    return None


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def _rlimit_available() -> tuple[int | None, str]:
    """What ``RLIMIT_AS`` and ``RLIMIT_DATA`` leave of the address space (``ulimit -v``, ``-d``)."""
    best: tuple[int | None, str] = (None, "")
    for name, limit_id, field_name in (("RLIMIT_AS", resource.RLIMIT_AS, "VmSize"),
                                       ("RLIMIT_DATA", resource.RLIMIT_DATA, "VmData")):
        soft, _ = resource.getrlimit(limit_id)
        if soft == resource.RLIM_INFINITY:
            continue
        used = _status_kb(field_name)
        left = max(0, soft - (used or 0))
        if best[0] is None or left < best[0]:
            best = (left, f"{name} (ulimit -{'v' if name == 'RLIMIT_AS' else 'd'}) {format_bytes(soft)}, "
                          f"{format_bytes(used or 0)} of it in use")
    return best


def _status_kb(field_name: str) -> int | None:
    try:
        text = Path("/proc/self/status").read_text()
    except OSError:
        return None
    m = re.search(rf"^{field_name}:\s+(\d+)\s*kB", text, re.M)
    return int(m.group(1)) * 1024 if m else None


def available_memory() -> tuple[int | None, str]:
    """``(bytes, where the figure comes from)``: the memory a run may use now, or ``(None, "")``
    when nothing can be told (see the module docstring)."""
    candidates: list[tuple[int, str]] = []
    mem = _meminfo_available()
    if mem is not None:
        candidates.append((mem, "MemAvailable in /proc/meminfo"))
    else:
        free = _sysconf_available()
        if free is not None:
            candidates.append((free, "free physical memory (sysconf)"))
    group = _cgroup_available()
    if group is not None:
        candidates.append((group, "the memory limit of this process's cgroup (container) less its usage"))
    left, what = _rlimit_available()
    if left is not None:
        candidates.append((left, what))
    if not candidates:
        return None, ""
    return min(candidates)


def memory_limit(explicit: int | None = None) -> tuple[int | None, str]:
    """The budget a run is checked against: ``explicit`` (``Executor(memory_limit=)``), else the
    environment's :data:`LIMIT_VARIABLE`, else :func:`available_memory`.  ``(None, ...)``
    means no check."""
    if explicit is not None:
        return (explicit or None), "memory_limit"
    text = os.environ.get(LIMIT_VARIABLE)
    if text is not None:
        try:
            return parse_bytes(text), LIMIT_VARIABLE
        except ValueError as exc:
            raise RenderGraphError(f"{LIMIT_VARIABLE}={text}: {exc}", hint="e.g. 8G, or 0 to switch the check off") \
                from None
    return available_memory()


def exceeds(estimate: MemoryEstimate, *, limit: int | None = None) -> tuple[bool, int | None]:
    """``(whether estimate exceeds the budget, the budget)`` (see :func:`memory_limit`;
    ``limit`` is an explicit one; ``None``: no budget).  An estimate under :data:`NEGLIGIBLE`
    never exceeds the memory available."""
    if estimate.peak_bytes <= NEGLIGIBLE and limit is None:
        return False, None
    budget, _ = memory_limit(limit)
    return (budget is not None and estimate.peak_bytes > budget), budget


def check_memory(estimate: MemoryEstimate, *, limit: int | None = None, file: str | None = None,
                 note: str = "") -> None:
    """Raise :class:`MemoryEstimateError` when ``estimate`` exceeds the budget (see
    :func:`memory_limit`; ``limit`` is an explicit one); ``note`` (why the run is not
    rendered in tiles) joins the message."""
    if estimate.peak_bytes <= NEGLIGIBLE and limit is None:
        return
    budget, source = memory_limit(limit)
    if budget is None or estimate.peak_bytes <= budget:
        return
    raise MemoryEstimateError(
        f"the run would need {estimate.describe()}, but {format_bytes(budget)} is available ({source}); "
        f"{note + '; ' if note else ''}nothing was run", file=file, node=None,
        hint=f"{FIX} (or set {LIMIT_VARIABLE} to a budget you know is there)",
        estimate=estimate, available=budget, source=source)
