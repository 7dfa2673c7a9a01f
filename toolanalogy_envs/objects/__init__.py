"""Built-in tools: the tasks' source tools, their test variants and (later) the object library.

Every object is registered under a name with :func:`register_tool` and built on demand with
:func:`make_tool`. :func:`load_tool_file` reads a user's tool from a JSON file (or a mesh with a
JSON sidecar).
"""

from toolanalogy_envs.objects.registry import (
    ToolEntry,
    load_tool_file,
    make_tool,
    register_tool,
    tool_entries,
    tool_names,
)

__all__ = [
    "ToolEntry",
    "load_tool_file",
    "make_tool",
    "register_tool",
    "tool_entries",
    "tool_names",
]
