"""One exception hierarchy for everything rendergraph reports to a user.

Every error is a :class:`RenderGraphError` and also subclasses the builtin a caller would
naturally catch (``ValueError``, ``TypeError``, ``FileNotFoundError``, ...).  Each carries
the offending location as attributes (``file``, ``node``, ``port``, ``param``) so tools can
point at it, and its message is one paragraph that names the place and, where there is one,
the fix.  The CLI prints ``str(error)`` and exits with status 2, without a traceback.

Code that catches an error to add where it happened uses :meth:`RenderGraphError.with_context`,
which keeps the error's class and every attribute.  Graph validation collects every problem
it can find and raises :class:`GraphValidationError` (one line per problem) when there are
several.
"""

from __future__ import annotations

import copy
from typing import Any, Self


class RenderGraphError(Exception):
    """Base of every error rendergraph raises on purpose.

    Attributes:
        file: the graph, scene or data file the problem is in, or ``None``.
        node: the graph node id, or ``None``.
        port: the input/output port name, or ``None``.
        param: the parameter name, or ``None``.
        hint: the suggested fix (already part of the message), or ``None``.
        message: the message as given, without location or fix.
        extra: further keyword attributes (``pass_name``, ``expected``, ``got``, ``cycle``,
            ``unknown``...), also readable as attributes: ``err.expected``.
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
        self.message = message
        self.file = file
        self.node = node
        self.port = port
        self.param = param
        self.hint = hint
        self.extra = extra
        super().__init__(self._render())

    def _render(self) -> str:
        """The full text: location prefix, the message, then the fix."""
        where = []
        if self.file:
            where.append(f"{self.file}:")
        if self.node:
            pass_name = self.extra.get("pass_name")
            node = f"node '{self.node}'" + (f" ({pass_name})" if pass_name else "") + ":"
            # A node added to an error about a data file (a mesh the scene node read) goes
            # first: "node 'scene' (scene): bunny.obj: ...", not "bunny.obj: node 'scene'".
            where.insert(0 if self.__dict__.get("_node_outside_file") else len(where), node)
        text = " ".join(where + [self.message])
        if self.hint:
            text = f"{text.rstrip('.')}; {self.hint}"
        return text

    def __getattr__(self, name: str) -> Any:
        # ``expected``, ``got``, ``cycle``, ``unknown``... are given as keyword extras; read
        # them as attributes too (``err.expected``), as the hierarchy's docstring promises.
        extra = self.__dict__.get("extra")
        if extra is not None and name in extra:
            return extra[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def __copy__(self) -> Self:
        # What copy.copy does by default -- rebuild from __reduce__, then restore the state --
        # spelt out: tblib, which dask.distributed installs, registers a copyreg reducer for
        # every exception class, and its generic rebuild cannot make an error that is both a
        # ValueError and an OSError (SceneFileNotFoundError), so with_context would fail there.
        rebuild, args, *state = self.__reduce__()
        new = rebuild(*args)
        if state and state[0]:
            new.__setstate__(state[0])
        return new

    def with_context(self, *, file: str | None = None, node: str | None = None, port: str | None = None,
                     param: str | None = None, pass_name: str | None = None) -> Self:
        """A copy of this error, of the same class, with the missing location filled in.

        Every attribute is kept (``expected``, ``got``, ``cycle``, ``unknown``, ``hint``, a
        subclass's own ...); only location fields that are still ``None`` take the given
        values, so an error that already names its file or node keeps it.  The message is
        rebuilt once from the original text, so a location is never prefixed twice.  Raise
        the copy ``from`` the original to keep its traceback::

            except RenderGraphError as exc:
                raise exc.with_context(node=node_id, pass_name=cls.name) from exc
        """
        new = copy.copy(self)  # the class's own constructor, then every attribute of self
        new.extra = dict(self.extra)
        new.file = self.file if self.file is not None else file
        new.node = self.node if self.node is not None else node
        if self.node is None and node is not None and self.file is not None:
            new._node_outside_file = True
        new.port = self.port if self.port is not None else port
        new.param = self.param if self.param is not None else param
        if pass_name is not None and not new.extra.get("pass_name"):
            new.extra["pass_name"] = pass_name
        new.args = (new._render(),)
        return new


class GraphError(RenderGraphError, ValueError):
    """A graph file or graph object is malformed or inconsistent."""


class GraphValidationError(GraphError):
    """A graph has several problems; each is listed, on its own line, in the message.

    Attributes:
        problems: the individual errors, in the order the checks found them (each with its
            own class, location and fix).  A graph with a single problem raises that problem
            itself, not this.
    """

    def __init__(self, problems: list[RenderGraphError], file: str | None = None) -> None:
        lines = "\n".join(f"  {i}. {p}" for i, p in enumerate(problems, 1))
        super().__init__(f"the graph has {len(problems)} problems:\n{lines}", file=file)
        self.problems = list(problems)

    def __reduce__(self) -> tuple[Any, ...]:  # copy and pickle: rebuild from the problems
        return type(self), (self.problems, self.file), dict(self.__dict__)


def raise_problems(problems: list[RenderGraphError], *, file: str | None = None) -> None:
    """Raise nothing for no problem, the problem itself for one, a
    :class:`GraphValidationError` listing all of them for several."""
    if len(problems) == 1:
        raise problems[0]
    if problems:
        raise GraphValidationError(problems, file=file)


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


class FileAccessError(RenderGraphError, OSError):
    """A file or directory the run reads or writes cannot be used: the message names the path
    the user gave and the cause in words (``cannot write out.png: no space left on the device``).

    Attributes:
        path: that path.
        cause: the cause in words (also in the message).
        errno: the operating system's error number, as on any ``OSError``.
    """

    def __str__(self) -> str:  # OSError would print "[Errno N] ..." once errno is set
        return Exception.__str__(self)
