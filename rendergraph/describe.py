"""Human-readable descriptions of passes (``rendergraph passes``)."""

from __future__ import annotations

import inspect
from typing import Any

from .passdef import Pass


def _first_line(text: str | None) -> str:
    return (inspect.cleandoc(text or "").splitlines() or [""])[0]


def pass_summary(cls: type[Pass]) -> str:
    """A few lines: name, one-line doc, typed ports and parameters."""
    lines = [f"{cls.name}: {_first_line(cls.__doc__)}"]
    for name, inp in cls.inputs.items():
        opt = f" (optional, default: {inp.default or 'none'})" if inp.optional else ""
        lines.append(f"    in   {name}: {inp.spec.describe()}{opt}")
    for name, out in cls.outputs.items():
        lines.append(f"    out  {name}: {out.spec.describe()}")
    if getattr(cls, "dynamic_outputs", False):
        lines.append("    out  (determined by the file it reads)")
    for name, info in cls.param_info.items():
        rng = info.describe_range()
        lines.append(f"    par  {name}: {info.type_name} = {info.default!r}{' ' + rng if rng else ''}")
    return "\n".join(lines)


def pass_detail(cls: type[Pass]) -> str:
    """Everything about one pass: docstring, ports with docs, parameters with ranges and docs."""
    out = [f"{cls.name}  ({cls.__module__}.{cls.__qualname__}, version {cls.code_version()})", ""]
    doc = inspect.cleandoc(cls.__doc__ or "")
    if doc:
        out += [doc, ""]
    out.append("inputs:")
    if not cls.inputs:
        out.append("    (none)")
    for name, inp in cls.inputs.items():
        req = f"optional; when unconnected: {inp.default or 'none'}" if inp.optional else "required"
        out.append(f"    {name}: {inp.spec.describe()}  [{req}]")
        reads = _reads(cls, inp)
        if reads:
            out.append(f"        {reads}")
        if inp.doc:
            out.append(f"        {inp.doc}")
    out.append("outputs:")
    if getattr(cls, "dynamic_outputs", False):
        out.append("    determined by the file it reads")
    for name, o in cls.outputs.items():
        out.append(f"    {name}: {o.spec.describe()}")
        if o.doc:
            out.append(f"        {o.doc}")
    out.append("parameters:")
    if not cls.param_info:
        out.append("    (none)")
    for name, info in cls.param_info.items():
        rng = info.describe_range()
        out.append(f"    {name}: {info.type_name} = {info.default!r}{'  ' + rng if rng else ''}")
        if info.doc:
            out.append(f"        {info.doc}")
    return "\n".join(out)


def passes_markdown(passes: dict[str, type[Pass]]) -> str:
    """``docs/passes.md``: every pass with its ports, parameters and docstring (cost included)."""
    out = ["# Built-in passes", "",
           "Generated from the registry by `rendergraph passes --markdown > docs/passes.md`; a test keeps it current.",
           "Types read `dtype x channels semantic/space` (see [conventions](conventions.md)); measured costs are in",
           "[performance.md](performance.md).", ""]
    for name, cls in passes.items():
        out += [f"## `{name}`", ""]
        doc = inspect.cleandoc(cls.__doc__ or "")
        if doc:
            out += [doc, ""]
        if cls.inputs:
            out += ["| input | type | required | when unconnected | notes |", "| --- | --- | --- | --- | --- |"]
            for pname, inp in cls.inputs.items():
                notes = "; ".join(x for x in (_reads(cls, inp), inp.doc) if x)
                out.append(f"| `{pname}` | {inp.spec.describe()} | {'no' if inp.optional else 'yes'} | "
                           f"{inp.default if inp.optional else ''} | {notes} |")
            out.append("")
        if getattr(cls, "dynamic_outputs", False):
            out += ["Outputs: the ports recorded in the file, with their recorded types.", ""]
        if cls.outputs:
            out += ["| output | type | notes |", "| --- | --- | --- |"]
            for pname, o in cls.outputs.items():
                out.append(f"| `{pname}` | {o.spec.describe()} | {o.doc} |")
            out.append("")
        if cls.param_info:
            out += ["| parameter | type | default | range | notes |", "| --- | --- | --- | --- | --- |"]
            for pname, info in cls.param_info.items():
                out.append(f"| `{pname}` | {info.type_name.replace('|', chr(92) + '|')} | `{info.default!r}` | "
                           f"{info.describe_range()} | "
                           f"{info.doc} |")
            out.append("")
    return "\n".join(out).rstrip() + "\n"


def _reads(cls: type[Pass], inp: Any) -> str:
    """``reads geometry, camera`` for an input that declares the parts it reads, else ``""``."""
    spec = inp.spec
    if not getattr(spec, "parts", ()):
        return ""
    hooked = type.__getattribute__(cls, "parts_read") is not Pass.parts_read
    if inp.reads is None:
        return "" if not hooked else "reads: depends on the parameters"
    parts = ", ".join(inp.reads) or "nothing"
    return f"reads {parts}" + (" (by default; the parameters decide)" if hooked else "")
