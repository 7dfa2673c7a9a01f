"""Tool distributions: which tool an env holds in each episode.

``gym.make(env_id, tool=...)`` takes one tool (a :class:`~toolanalogy_envs.Tool`, a registered
name or a tool file) or a distribution over tools, which :func:`tool_distribution` builds from:

* a sequence of tools (``Tool`` objects, names or files, mixed freely): each reset draws one
  uniformly;
* the name of a built-in set, :data:`TOOL_SETS`: ``"source"``, ``"variants"``, ``"library"``
  or ``"zoo"``, the registered tools of that role for the env's task (``"edits"``, the source
  tool's counterfactual edits, is made by ``toolanalogy_reasoner``, which the envs never
  import: build them there and pass the list or a callable);
* a callable ``(np_random) -> Tool | str``: called at each reset with the env's generator.

Every draw comes from the env's ``np_random``, so the same reset seed gives the same tool.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from toolanalogy_envs.errors import ToolError
from toolanalogy_envs.tool import Tool

__all__ = ["TOOL_SETS", "ToolChoice", "ToolDistribution", "ToolSampler", "tool_distribution"]

#: Built-in set name -> registry role of its tools (filtered by the env's task).
TOOL_SETS: dict[str, str] = {
    "source": "source",
    "variants": "variant",
    "library": "library",
    "zoo": "zoo",
}
_EDITS = "edits"


class ToolDistribution:
    """Draws the tool of an episode from a generator."""

    def first(self) -> Tool:
        """The tool the env is built with before its first reset (no generator is used)."""
        raise NotImplementedError

    def sample(self, rng: np.random.Generator) -> Tool:
        """The tool of the next episode, drawn from ``rng``."""
        raise NotImplementedError


class ToolChoice(ToolDistribution):
    """A uniform (or weighted) choice among a fixed list of tools.

    Args:
        tools: The tools, at least one.
        weights: Optional probabilities (len(tools),); normalised here.
    """

    def __init__(self, tools: Sequence[Tool], weights: Sequence[float] | None = None) -> None:
        if len(tools) == 0:
            raise ToolError("a tool distribution needs at least one tool; got an empty list")
        self.tools = tuple(tools)
        self.weights = None
        if weights is not None:
            w = np.asarray(weights, dtype=float)
            if w.shape != (len(self.tools),) or np.any(w < 0) or not np.isfinite(w).all() \
                    or w.sum() <= 0:
                raise ToolError(f"weights must be {len(self.tools)} non-negative numbers with a "
                                f"positive sum, got {weights!r}")
            self.weights = w / w.sum()

    @property
    def names(self) -> list[str]:
        """The tools' names, in order."""
        return [t.name for t in self.tools]

    def first(self) -> Tool:
        return self.tools[0]

    def sample(self, rng: np.random.Generator) -> Tool:
        if len(self.tools) == 1:
            return self.tools[0]
        if self.weights is None:
            return self.tools[int(rng.integers(len(self.tools)))]
        return self.tools[int(rng.choice(len(self.tools), p=self.weights))]

    def __repr__(self) -> str:
        return f"ToolChoice({self.names})"


class ToolSampler(ToolDistribution):
    """A user's function ``(np_random) -> Tool | name | file`` called at every reset.

    Args:
        fn: The function; it must draw only from the generator it is given.
        resolve: Turns what ``fn`` returns into a Tool (names and files are looked up).
    """

    def __init__(self, fn: Callable[[np.random.Generator], Any],
                 resolve: Callable[[Any], Tool]) -> None:
        self.fn = fn
        self.resolve = resolve

    def first(self) -> Tool:
        return self.sample(np.random.default_rng(0))

    def sample(self, rng: np.random.Generator) -> Tool:
        drawn = self.fn(rng)
        try:
            return self.resolve(drawn)
        except ToolError as exc:
            raise ToolError(f"the tool callable {self.fn!r} returned {drawn!r}, which is not a "
                            f"tool: {exc}") from exc

    def __repr__(self) -> str:
        return f"ToolSampler({self.fn!r})"


def tool_distribution(tool: Any, task: str, resolve: Callable[[Any], Tool]
                      ) -> ToolDistribution | None:
    """The distribution ``tool`` describes, or None when it names a single tool.

    Args:
        tool: What the user passed as ``tool=`` (see the module docstring).
        task: The env's task name (``"pull"``), which picks a built-in set's tools.
        resolve: Turns one tool (Tool, name, file, None) into a Tool, with the env's mass
            override applied.

    Raises:
        ToolError: An empty sequence, an empty set, or ``"edits"`` (made by the reasoner).
    """
    if tool is None or isinstance(tool, Tool):
        return None
    if isinstance(tool, str):
        if tool == _EDITS:
            raise ToolError(
                "tool='edits': the source tool's counterfactual edits are made by "
                "toolanalogy_reasoner, which the envs do not import. Build them there, e.g. "
                "cfs = toolanalogy_reasoner.counterfactuals.generate_counterfactuals(...), and "
                "pass tool=[...the edited Tools...] or a callable (np_random) -> Tool"
            )
        if tool not in TOOL_SETS:
            return None  # a tool name or a file: resolve_tool handles (and checks) it
        from toolanalogy_envs.objects import tool_names

        names = tool_names(task=task, role=TOOL_SETS[tool])
        if not names:
            raise ToolError(f"the tool set {tool!r} has no tools for the task {task!r}; use one "
                            f"of {sorted(TOOL_SETS)} or pass a list of tools")
        return ToolChoice([resolve(n) for n in names])
    if isinstance(tool, ToolChoice):  # the mass override reaches every tool of the list
        return ToolChoice([resolve(t) for t in tool.tools], tool.weights)
    if isinstance(tool, ToolDistribution):
        return tool
    if callable(tool):
        return ToolSampler(tool, resolve)
    if isinstance(tool, Sequence) or isinstance(tool, np.ndarray):
        return ToolChoice([resolve(t) for t in tool])
    raise ToolError(
        f"tool must be a Tool, a tool name or file, a list of those, a set name "
        f"({', '.join(sorted(TOOL_SETS))}) or a callable (np_random) -> Tool; got "
        f"{type(tool).__name__}"
    )
