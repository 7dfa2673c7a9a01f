"""One module per task; each defines a ToolEnv subclass whose docstring is its spec."""
