"""evolve's version, in one place: the package, the CLI and every run's record read it."""

__version__ = "0.2.0"
