"""blockrun: declarative block-diagram simulation (the framework: blocks, diagrams, runner, CLI)."""

__version__ = "0.1.0"
