"""ToolAnalogy reasoner: sweeps, counterfactual editing, causal discovery and tool selection.

Subpackages are imported on demand (``toolanalogy_reasoner.sweeps`` and later ones), so importing
this package stays cheap.
"""

from toolanalogy_reasoner.errors import ReasonerError

__all__ = ["ReasonerError"]
