"""The command-line tools: ``rendergraph run|passes|inspect|compare|sweep|bake-normals|show``.

Everything here sits on top of the framework, the render math and the scenes; nothing in the
framework imports it.
"""

from __future__ import annotations

from .main import main

__all__ = ["main"]
