"""One exception hierarchy for everything rendergraph reports to a user.

Every error is a :class:`RenderGraphError` and also subclasses the builtin a caller would
naturally catch (``ValueError``, ``TypeError``, ``FileNotFoundError``, ...).  Each carries
the offending location as attributes (``file``, ``node``, ``port``, ``param``) so tools can
point at it, and its message is one paragraph that names the place and, where there is one,
the fix.  The CLI prints ``str(error)`` and exits with status 2, without a traceback.
"""

from __future__ import annotations

from typing import Any


class RenderGraphError(Exception):
    """Base of every error rendergraph raises on purpose.

    Attributes:
        file: the graph, scene or data file the problem is in, or ``None``.
        node: the graph node id, or ``None``.
        port: the input/output port name, or ``None``.
        param: the parameter name, or ``None``.
        hint: the suggested fix (already part of the message), or ``None``.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        node: str | None = None,
        port: str | None = None,
        param: str | None = None,
        hint: str | None = None,
        **extra: Any,
    ) -> None:
        self.file = file
        self.node = node
        self.port = port
        self.param = param
        self.hint = hint
        self.extra = extra
        where = []
        if file:
            where.append(f"{file}:")
        if node:
            where.append(f"node '{node}'" + (f" ({extra['pass_name']})" if extra.get("pass_name") else "") + ":")
        text = " ".join(where + [message])
        if hint:
            text = f"{text.rstrip('.')}; {hint}"
        super().__init__(text)


class GraphError(RenderGraphError, ValueError):
    """A graph file or graph object is malformed or inconsistent."""


class GraphSyntaxError(GraphError):
    """A graph file is not valid JSON (the message has line and column)."""


class UnknownPassError(GraphError, KeyError):
    """A node names a pass that is not registered."""

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return Exception.__str__(self)


class ParameterError(GraphError):
    """A parameter is unknown, of the wrong type, or out of range."""


class ConnectionError_(GraphError):
    """An input is missing or wired to a node/port that does not exist."""


class BufferTypeError(RenderGraphError, TypeError):
    """A producer's buffer spec does not satisfy the consumer's."""


class CycleError(GraphError):
    """The graph has a cycle; the message prints it as a path."""


class PassDefinitionError(RenderGraphError, TypeError):
    """A pass class declares its inputs, outputs or parameters wrongly (raised at class creation)."""


class RegistryError(RenderGraphError, ValueError):
    """Two passes claim one name, or a plugin cannot be loaded."""


class PassExecutionError(RenderGraphError, RuntimeError):
    """A pass failed while running, or returned outputs that break its declaration."""


class SceneError(RenderGraphError, ValueError):
    """A scene or mesh file is missing, unreadable or holds invalid data."""


class SceneFileNotFoundError(SceneError, FileNotFoundError):
    """A scene, mesh or texture file does not exist."""


class ExrError(RenderGraphError, ValueError):
    """An OpenEXR file cannot be read or does not hold what was expected."""


class CacheError(RenderGraphError, OSError):
    """An on-disk cache entry is unreadable (reported, discarded and recomputed)."""
