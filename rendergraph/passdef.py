"""How a pass declares itself: typed inputs, outputs and parameters, checked at class creation.

A pass is a small class whose math lives in a pure function beside it::

    @register_pass("invert")
    class InvertPass(Pass):
        '''1 - x for any scalar buffer.'''

        src = Input(BufferSpec("float32", 1, "any", "any"))
        out = Output(BufferSpec("float32", 1, "scalar"))

        @dataclass(frozen=True)
        class Params:
            gain: float = param(1.0, range=(0.0, 10.0), doc="multiplier")

        def run(self, src):
            return {"out": (1.0 - src) * self.params.gain}

Declarations are checked when the class is defined (:class:`PassDefinitionError`), so a broken
pass fails at import, not mid-render: ``run`` must take exactly the declared inputs, parameter
defaults must have their declared types and lie in range, and outputs must be concrete.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import math
import types
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from .buffers import BufferSpec, ResourceSpec, TypeSpec
from .codeversion import module_version
from .errors import PassDefinitionError


class Input:
    """An input port.

    Args:
        spec: what the port accepts.
        optional: whether it may be left unconnected; ``run`` then receives ``None``.
        default: for optional inputs, what the pass assumes when unconnected (documentation
            shown by ``rendergraph passes``, e.g. ``"1 (unoccluded)"``).
        doc: one line for ``rendergraph passes``.
        reads: for a parted resource (the scene), the parts the pass reads, e.g.
            ``("geometry", "camera")``: the node's cache key covers only those, and ``run``
            receives a view of the value on which reading any other part raises.  ``None``
            (the default) reads all of it.  Part names are checked when the class is defined;
            :meth:`Pass.parts_read` may narrow them by parameter.
        essential: for an optional input, that the node has nothing to do without it once it
            is connected: when the scene's data prunes its producer (a shadow map for a light
            that casts none), this node is pruned too instead of running on ``None``.  A blur
            of a pruned visibility is pruned, and its consumer sees no visibility (lit).
    """

    def __init__(self, spec: TypeSpec, *, optional: bool = False, default: str = "", doc: str = "",
                 reads: Sequence[str] | None = None, essential: bool = False) -> None:
        self.spec = spec
        self.optional = optional
        self.essential = essential
        self.default = default
        self.doc = doc
        self.reads: tuple[str, ...] | None = None if reads is None else (
            (reads,) if isinstance(reads, str) else tuple(reads))
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return f"Input({self.name}: {self.spec.describe()}{', optional' if self.optional else ''})"


class Output:
    """An output port; ``spec`` must be concrete (no ``"any"``)."""

    def __init__(self, spec: TypeSpec, *, doc: str = "") -> None:
        self.spec = spec
        self.doc = doc
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return f"Output({self.name}: {self.spec.describe()})"


def param(
    default: Any,
    *,
    range: tuple[float | None, float | None] | None = None,  # noqa: A002 - reads best at call sites
    choices: Sequence[Any] | None = None,
    doc: str = "",
    open_range: bool = False,
    finite: bool = True,
) -> Any:
    """A parameter field for a pass's ``Params`` dataclass.

    Args:
        default: default value (must itself be valid).
        range: inclusive ``(lo, hi)`` bounds for numbers; either may be ``None`` (unbounded,
            but still finite).
        choices: allowed values for strings (or any hashable).
        doc: one line, with units.
        open_range: treat the bounds as exclusive.
        finite: floats must be finite (no ``inf``, no NaN), whatever the range says.  Set
            ``False`` only for a parameter whose code gives ``inf`` a meaning; no built-in pass
            does.  NaN is never accepted.
    """
    meta = {"range": range, "choices": tuple(choices) if choices is not None else None, "doc": doc,
            "open_range": open_range, "finite": finite}
    if isinstance(default, (list, dict, set)):
        raise TypeError("mutable parameter defaults are not allowed; use a tuple")
    return dataclasses.field(default=default, metadata=meta)


#: Integer parameters must fit a signed 64-bit integer: numpy and the numba kernels hold them so.
INT_RANGE = (-(2**63), 2**63 - 1)


@dataclass(frozen=True)
class ParamInfo:
    """A parameter as the validator and the docs see it."""

    name: str
    type: Any  # int | float | bool | str | tuple[float, ...] | Optional of those
    default: Any
    range: tuple[float | None, float | None] | None
    choices: tuple[Any, ...] | None
    doc: str
    open_range: bool
    finite: bool = True

    @property
    def type_name(self) -> str:
        return _type_name(self.type)

    def check(self, value: Any) -> tuple[Any, str | None]:
        """Coerce ``value`` to the declared type; return ``(value, None)`` or ``(None, why)``."""
        value, why = _coerce(self.type, value)
        if why:
            return None, why
        if value is None:
            return value, None
        if self.choices is not None and value not in self.choices:
            return None, f"must be one of {', '.join(map(repr, self.choices))}, got {_shown(value)}"
        lo, hi = self.range if self.range is not None else (None, None)
        items = value if isinstance(value, tuple) else (value,)
        for v in items:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                continue
            if v != v:  # NaN compares false with everything
                return None, "must not be NaN"
            if isinstance(v, float) and self.finite and not math.isfinite(v):
                return None, f"must be finite, got {_shown(value)}"
            if isinstance(v, int) and not INT_RANGE[0] <= v <= INT_RANGE[1]:
                return None, f"must fit in a 64-bit integer, got {_shown(value)}"
            if lo is not None and (v < lo or (self.open_range and v == lo)):
                return None, f"must be {'>' if self.open_range else '>='} {lo}, got {_shown(value)}"
            if hi is not None and (v > hi or (self.open_range and v == hi)):
                return None, f"must be {'<' if self.open_range else '<='} {hi}, got {_shown(value)}"
        return value, None

    def describe_range(self) -> str:
        if self.choices is not None:
            return "{" + ", ".join(map(str, self.choices)) + "}"
        if self.range is not None:
            lo, hi = self.range
            lb, rb = ("(", ")") if self.open_range else ("[", "]")
            if lo is None:  # an open end: finite parameters never reach the infinity
                lb = "[" if not self.finite else "("
            if hi is None:
                rb = "]" if not self.finite else ")"
            return f"{lb}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{rb}"
        return ""


def _shown(value: Any, limit: int = 60) -> str:
    """``repr(value)`` for a message, cut to ``limit`` characters (a hostile value may be huge)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 12] + "..." + text[-9:]


def _type_name(t: Any) -> str:
    origin = typing.get_origin(t)
    if origin in (typing.Union, types.UnionType):
        return " | ".join(_type_name(a) for a in typing.get_args(t))
    if origin is tuple:
        args = typing.get_args(t)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"tuple[{_type_name(args[0])}, ...]"
        return "tuple[" + ", ".join(_type_name(a) for a in args) + "]"
    if t is type(None):
        return "None"
    return getattr(t, "__name__", str(t))


def _coerce(t: Any, value: Any) -> tuple[Any, str | None]:
    """Check ``value`` against type ``t`` (ints widen to float, lists to tuples)."""
    origin = typing.get_origin(t)
    if origin in (typing.Union, types.UnionType):
        errors = []
        for arg in typing.get_args(t):
            v, why = _coerce(arg, value)
            if why is None:
                return v, None
            errors.append(why)
        return None, f"expected {_type_name(t)}, got {type(value).__name__} {_shown(value)}"
    if t is type(None):
        return (None, None) if value is None else (None, f"expected None, got {_shown(value)}")
    if origin is tuple:
        args = typing.get_args(t)
        if not isinstance(value, (list, tuple)):
            return None, f"expected {_type_name(t)}, got {type(value).__name__} {_shown(value)}"
        if len(args) == 2 and args[1] is Ellipsis:
            args = (args[0],) * len(value)
        if len(args) != len(value):
            return None, f"expected {len(args)} values ({_type_name(t)}), got {len(value)}"
        out = []
        for a, v in zip(args, value):
            cv, why = _coerce(a, v)
            if why:
                return None, f"expected {_type_name(t)}, got {_shown(value)} ({why})"
            out.append(cv)
        return tuple(out), None
    if t is bool:
        if isinstance(value, bool):
            return value, None
        return None, f"expected bool, got {type(value).__name__} {_shown(value)}"
    if t is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value), None
            return None, f"expected int, got {type(value).__name__} {_shown(value)}"
        return value, None
    if t is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return None, f"expected float, got {type(value).__name__} {_shown(value)}"
        try:
            return float(value), None
        except OverflowError:  # an int beyond any double
            return None, f"must be finite, got an integer of {len(str(abs(value)))} digits"
    if t is str:
        if isinstance(value, str):
            return value, None
        return None, f"expected str, got {type(value).__name__} {_shown(value)}"
    return None, f"unsupported parameter type {_type_name(t)}"


_ALLOWED_SCALARS = (int, float, bool, str)


def _check_param_type(t: Any) -> bool:
    origin = typing.get_origin(t)
    if origin in (typing.Union, types.UnionType):
        return all(_check_param_type(a) for a in typing.get_args(t))
    if origin is tuple:
        return all(a is Ellipsis or _check_param_type(a) for a in typing.get_args(t))
    return t in _ALLOWED_SCALARS or t is type(None)


@dataclass(frozen=True)
class _NoParams:
    """This pass has no parameters."""


class Pass:
    """Base class of every pass.

    Class attributes set by subclasses:
        inputs / outputs: declared with :class:`Input` / :class:`Output` attributes.
        Params: a frozen dataclass of parameters built with :func:`param`.
        version: the code version used in cache keys; by default a hash of the source of the
            module that defines the pass and of every module it imports inside ``rendergraph``
            (and inside the pass's own package), transitively (:mod:`rendergraph.codeversion`).
            An edit to any helper the pass uses changes its keys; nothing is listed by hand.

    Instance attributes available in :meth:`run`:
        params: the validated ``Params`` instance.
        demanded: the output names the graph needs; a multi-output pass should compute only
            these (it may return more; extras are dropped).
        node_id: this node's id in the graph.
        context: the :class:`~rendergraph.executor.RunContext` (graph file, scene override).
        pruned_inputs: the connected inputs whose producers the scene's data pruned
            (:meth:`prune_reason`); ``run`` receives ``None`` for them.

    A long :meth:`run` may say how far it has got with :meth:`report_progress`; a source
    says which files it read with :meth:`files_read`.
    """

    name: ClassVar[str] = ""  # set by register_pass
    Params: ClassVar[type] = _NoParams
    version: ClassVar[str | None] = None
    inputs: ClassVar[dict[str, Input]] = {}
    outputs: ClassVar[dict[str, Output]] = {}
    param_info: ClassVar[dict[str, ParamInfo]] = {}
    #: Set True for passes that read files: they must implement :meth:`cache_token`.
    is_source: ClassVar[bool] = False
    #: Set True when outputs depend on parameters (see :meth:`resolve_outputs`).
    dynamic_outputs: ClassVar[bool] = False
    #: Memory :meth:`run` needs while it runs, beyond its outputs, per pixel of its largest
    #: output frame (the rasterizer's depth, triangle and barycentric buffers); used by the
    #: up-front memory estimate (:mod:`rendergraph.estimate`), measured per pass by
    #: ``benchmarks/memory_estimate.py``.
    working_bytes_per_pixel: ClassVar[float] = 0.0

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        _finalize_pass_class(cls)

    def __init__(self, params: Any = None, *, node_id: str = "", demanded: frozenset[str] | None = None,
                 context: Any = None) -> None:
        self.params = params if params is not None else self.Params()
        self.node_id = node_id or self.name
        self.demanded = frozenset(self.outputs) if demanded is None else demanded
        self.context = context
        self.pruned_inputs: frozenset[str] = frozenset()
        self._progress_sink: Callable[[float], None] | None = None  # set by the executor during run()

    # -- hooks -------------------------------------------------------------------------------

    def run(self, **inputs: Any) -> Mapping[str, Any]:  # pragma: no cover - abstract
        raise NotImplementedError

    def cache_token(self) -> str | None:
        """Extra cache-key material: source passes return a hash of the content they read."""
        return None

    def files_read(self) -> Sequence[str]:
        """Sources: every file this node read to key and produce its outputs (a scene file,
        its meshes, textures and MTL libraries; an EXR dump), after :meth:`cache_token`.

        The run report lists them per node, and ``rendergraph run --watch`` re-runs when one
        changes.  Default: none.
        """
        return ()

    def report_progress(self, done: float, total: float) -> None:
        """Say, from inside :meth:`run`, that ``done`` of ``total`` units of work are done
        (chunks of rays, rows, samples: any unit, as long as the two agree).

        The executor hands the fraction to its observers as ``on_node_progress`` (the
        terminal line shows it with the time left); outside a run it does nothing.  Call it
        as often as is natural -- every chunk -- the display throttles itself.  A pass that
        never calls it shows the time it has taken only.  ``total <= 0`` means there was
        nothing to do: the fraction is 1.
        """
        sink = getattr(self, "_progress_sink", None)
        if sink is None:
            return
        fraction = 1.0 if total <= 0 else min(1.0, max(0.0, float(done) / float(total)))
        sink(fraction)

    def parts_read(self, port: str) -> frozenset[str] | None:
        """The parts of input ``port`` (a parted resource, such as the scene) this node reads,
        or ``None`` for all of it.

        By default the declaration (``Input(SCENE, reads=(...))``).  Override it when the
        parts depend on the parameters -- ``shadow_map`` reads one light's pose, and the
        camera only when its map is fitted to the view.  The node's key covers exactly these
        parts, and :meth:`run` (and :meth:`prune_reason`) see a view of the value that lets
        nothing else be read, so a declaration cannot silently go stale.
        """
        reads = self.inputs[port].reads
        return None if reads is None else frozenset(reads)

    def early_output(self, port: str) -> Any | None:
        """Sources: the value of output ``port`` when :meth:`cache_token` already produced it
        (the scene pass loads the scene to key it), else ``None``.

        The executor keys the consumers of a parted resource by the parts they read of this
        value, and hands it to their :meth:`prune_reason` before anything runs.
        """
        return None

    def prune_reason(self, known: Mapping[str, Any]) -> str | None:
        """Why this node should not run for this data, or ``None`` (the default) to run it.

        Consulted after its inputs are keyed, before anything runs; ``known`` holds the
        inputs a source has already produced (see :meth:`early_output`), as :meth:`run` would
        receive them -- typically the scene view.  A pruned node's consumers lose that input:
        one that required it is pruned too, an optional one receives ``None``.  Example:
        ``shadow_map`` for a light that casts no shadows.  What the hook reads must be part
        of the node's key, which the guarded view enforces.
        """
        return None

    def output_frames(self, frames: Mapping[str, tuple[int, int] | None]) -> Mapping[str, tuple[int, int] | None]:
        """``(H, W)`` of each output's frame, from the frames of the inputs (``frames``: input
        port -> ``(H, W)`` or ``None`` when unknown or unconnected), for the memory estimate
        made before anything runs (:mod:`rendergraph.estimate`).

        By default every output has the largest frame among the buffer inputs, or, with none,
        among the resource inputs that give one (the scene: its camera's resolution).  Passes
        that change the size override it (``resolve`` divides by its factor, ``shadow_map`` is
        ``resolution`` square, a source gives its own).  Return ``None`` for an output whose
        frame cannot be told: it is left out of the estimate.
        """
        buffers = [f for port, f in frames.items()
                   if f is not None and isinstance(self.inputs[port].spec, BufferSpec)]
        if not buffers:
            buffers = [f for port, f in frames.items() if f is not None
                       and isinstance(self.inputs[port].spec, ResourceSpec) and self.inputs[port].spec.gives_frame]
        frame = max(buffers, key=lambda f: f[0] * f[1]) if buffers else None
        return {port: frame for port in self.demanded}

    def output_bytes(self, port: str, spec: TypeSpec, frame: tuple[int, int] | None) -> int:
        """Bytes of output ``port`` (of type ``spec``) over ``frame`` for the memory estimate:
        pixels times ``channels * itemsize`` for a buffer, times the spec's ``bytes_per_pixel``
        for a resource."""
        if frame is None:
            return 0
        pixels = frame[0] * frame[1]
        if isinstance(spec, BufferSpec):
            return pixels * (spec.channels or 1) * _ITEMSIZE[spec.dtype]
        if isinstance(spec, ResourceSpec):
            return int(pixels * spec.bytes_per_pixel)
        return 0

    def working_bytes(self, frame: tuple[int, int] | None, known: Mapping[str, Any] | None = None) -> int:
        """Memory :meth:`run` needs beyond its outputs over its largest output ``frame``:
        :attr:`working_bytes_per_pixel` times its pixels, unless a pass says otherwise.
        ``known`` holds the inputs a source already produced (the loaded scene), as in
        :meth:`prune_reason`, for a pass whose need depends on them."""
        return 0 if frame is None else int(frame[0] * frame[1] * self.working_bytes_per_pixel)

    @classmethod
    def apron(cls, params: Any, frame: tuple[int, int]) -> int | None:
        """The neighbourhood, in pixels, this pass reads to compute one output pixel, for
        rendering in screen tiles (:mod:`rendergraph.tiling`); ``None`` (the default) when it
        cannot be bounded, which keeps any graph that runs it per tile from being tiled.
        ``frame`` is ``(H, W)`` of the whole frame in samples (the camera's full resolution),
        for a reach given as a fraction of the image (``gtao``'s ``max_radius``).

        Return ``r`` when the output at every pixel depends only on the inputs within ``r``
        pixels of it (a square: ``|dx|, |dy| <= r``) and on the pixel's own image
        coordinates, never on the buffer's size or where the buffer starts: run on a window
        that reaches at least ``r`` pixels beyond a tile, the tile comes out exactly as in the
        whole image.  ``0`` for a per-pixel pass (shading, tonemapping); a blur its radius.
        Outputs that are not frame buffers (a shadow map) must not depend on the window at
        all.  ``docs/writing-a-pass.md`` has the rules and an example.
        """
        return None

    @classmethod
    def plan_warnings(cls, node: Any, plan: Any) -> Iterable[str]:
        """What looks wrong about how ``plan`` uses ``node`` (this pass's
        :class:`~rendergraph.compile.PlannedNode`, with its parameters) although the graph is
        valid: each message becomes a :class:`~rendergraph.compile.PlanWarning` when the graph
        compiles, prefixed with the file and node.  Example: the scene node's ``supersample``
        with nothing resolving the samples before a requested output.  Default: none.
        """
        return ()

    @classmethod
    def resolve_outputs(cls, params: Any, context: Any) -> dict[str, Output]:
        """Output ports for these parameters; override when they depend on a file (EXR source)."""
        return cls.outputs

    # -- helpers -----------------------------------------------------------------------------

    @classmethod
    def code_version(cls) -> str:
        """The version string that enters cache keys (see class docstring)."""
        if cls.version is not None:
            return str(cls.version)
        cached = cls.__dict__.get("_code_version")
        if cached:
            return cached
        version = module_version(cls.__module__)
        if version is None:
            # No source file (a class defined in a REPL or notebook): hash the class body.
            try:
                src = inspect.getsource(cls)
            except (OSError, TypeError):
                src = cls.__qualname__
            version = hashlib.sha256(src.encode()).hexdigest()[:16]
        cls._code_version = version  # type: ignore[attr-defined]
        return version

    @classmethod
    def params_from_mapping(cls, values: Mapping[str, Any]) -> Any:
        """Build ``Params`` from already-validated values."""
        return cls.Params(**values)


_ITEMSIZE = {"float32": 4, "float16": 2, "uint8": 1, "int32": 4, "uint32": 4}


def _fail(cls: type, message: str) -> None:
    raise PassDefinitionError(f"pass class {cls.__module__}.{cls.__qualname__}: {message}")


def _finalize_pass_class(cls: type[Pass]) -> None:
    inputs: dict[str, Input] = {}
    outputs: dict[str, Output] = {}
    for klass in reversed(cls.__mro__):
        for key, value in vars(klass).items():
            if isinstance(value, Input):
                inputs[key] = value
                outputs.pop(key, None)
            elif isinstance(value, Output):
                outputs[key] = value
                inputs.pop(key, None)
    cls.inputs = inputs
    cls.outputs = outputs

    if "source_modules" in cls.__dict__:
        _fail(cls, "source_modules is no longer read: a pass's code version now covers every module it "
                   "imports (rendergraph.codeversion); delete the attribute")
    if inspect.isabstract(cls) or cls.__dict__.get("abstract", False):
        return

    if not outputs and not getattr(cls, "dynamic_outputs", False):
        _fail(cls, "declares no outputs; add at least one `name = Output(spec)`")
    for name, port in {**inputs, **outputs}.items():
        if not isinstance(port.spec, (BufferSpec, ResourceSpec)):
            _fail(cls, f"port '{name}' needs a BufferSpec or ResourceSpec, got {port.spec!r}")
        if name.startswith("_") or not name.isidentifier():
            _fail(cls, f"port name {name!r} must be a public identifier")
    for name, port in inputs.items():
        if port.reads is None:
            continue
        if not (isinstance(port.spec, ResourceSpec) and port.spec.parts):
            _fail(cls, f"input '{name}' declares reads={port.reads!r}, but {port.spec.describe()} has no parts")
        for part in port.reads:
            why = port.spec.check_part(part)
            if why:
                _fail(cls, f"input '{name}' declares reads={port.reads!r}: {why}")
    for name, port in outputs.items():
        if not port.spec.is_concrete:
            _fail(cls, f"output '{name}' has an open spec {port.spec.describe()}; outputs must be concrete")

    # Params: a frozen dataclass of supported types whose defaults are valid.
    params_cls = cls.Params
    if not (dataclasses.is_dataclass(params_cls) and isinstance(params_cls, type)):
        _fail(cls, "Params must be a dataclass (decorate it with @dataclass(frozen=True))")
    if not params_cls.__dataclass_params__.frozen:  # type: ignore[attr-defined]
        _fail(cls, "Params must be frozen (@dataclass(frozen=True)) so cache keys cannot drift")
    try:
        hints = typing.get_type_hints(params_cls)
    except Exception as exc:  # noqa: BLE001 - report any failure to resolve annotations
        _fail(cls, f"cannot resolve Params annotations: {exc}")
    infos: dict[str, ParamInfo] = {}
    for f in dataclasses.fields(params_cls):
        t = hints.get(f.name)
        if t is None or not _check_param_type(t):
            _fail(cls, f"parameter '{f.name}' has unsupported type {t!r}; use int, float, bool, str, "
                       "fixed tuples of those, or Optional of those")
        if f.default is dataclasses.MISSING:
            _fail(cls, f"parameter '{f.name}' needs a default")
        meta = f.metadata or {}
        info = ParamInfo(
            name=f.name, type=t, default=f.default, range=meta.get("range"), choices=meta.get("choices"),
            doc=meta.get("doc", ""), open_range=bool(meta.get("open_range", False)),
            finite=bool(meta.get("finite", True)),
        )
        _, why = info.check(f.default)
        if why:
            _fail(cls, f"default of parameter '{f.name}' is invalid: {why}")
        if f.name in inputs or f.name in outputs:
            _fail(cls, f"parameter '{f.name}' has the same name as a port")
        infos[f.name] = info
    cls.param_info = infos

    if cls.is_source and cls.cache_token is Pass.cache_token:
        _fail(cls, "is_source = True but cache_token() is not implemented; a source must key its cache "
                   "entries on the content it reads (return a hash of the files)")

    # run() must take exactly the declared inputs, by name.
    run = cls.__dict__.get("run") or getattr(cls, "run")
    if run is Pass.run:
        _fail(cls, "does not implement run()")
    sig = inspect.signature(run)
    params = [p for p in sig.parameters.values() if p.name != "self"]
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return
    names = {p.name for p in params}
    missing = set(inputs) - names
    extra = {p.name for p in params if p.default is p.empty} - set(inputs)
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"run() lacks argument(s) for input(s) {', '.join(sorted(missing))}")
        if extra:
            parts.append(f"run() has argument(s) {', '.join(sorted(extra))} that are not declared inputs")
        _fail(cls, "; ".join(parts))
