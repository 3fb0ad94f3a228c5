"""BridgeAD: the model, its training and evaluation, the planner adapter, and the `bridgead` CLI.

Importing this package is cheap: the model and torch load only when used.
"""

__version__ = "0.1.0"
