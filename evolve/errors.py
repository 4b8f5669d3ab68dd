"""The two kinds of failure a user is told about in one line.

`UsageError` is the user's to fix (bad flag, config value, run name): exit 2; `ArgumentError`, a
bad argument of a Python call, is one.
`RunFailure` stopped a run that was set up correctly (an env that raised, a worker that kept dying,
a disk that filled up): exit 1.
"""

import os
import traceback

DISTRIBUTION = "evolve-gym"  # the name on the package index; the import name is `evolve`


def install_hint(extra: str) -> str:
    """The command that installs one of the package's extras.

    >>> install_hint("ray")
    "pip install 'evolve-gym[ray]'"
    """
    return f"pip install '{DISTRIBUTION}[{extra}]'"


class UsageError(Exception):
    """Bad usage, bad configuration or a bad/missing run: exit code 2, one line on stderr."""


class ArgumentError(UsageError):
    """A bad argument of a Python call, named as the call names it: `episodes=0: must be >= 1`.

    It keeps the parameter, the value and the problem apart, so that the CLI can name the flag
    that set the value instead (`--episodes 0: must be >= 1`).
    """

    def __init__(self, parameter: str, value: object, problem: str) -> None:
        super().__init__(parameter, value, problem)
        self.parameter = parameter
        self.value = value
        self.problem = problem

    def __str__(self) -> str:
        value = self.value
        if isinstance(value, (str, os.PathLike)):  # a name or a file: shown whole
            shown = repr(os.fspath(value))
        else:
            shown = repr(value) if len(repr(value)) <= 60 else repr(value)[:57] + "..."
        return f"{self.parameter}={shown}: {self.problem}"


class RunFailure(Exception):
    """A run stopped by a failure it cannot recover from: exit code 1, one line on stderr."""


class EnvFault(RunFailure):
    """The environment raised an exception: exit code 1, one line naming the env and the message."""

    def __init__(self, env_id: str, message: str, traceback_text: str = "") -> None:
        super().__init__(env_id, message, traceback_text)
        self.env_id = env_id
        self.message = message
        self.traceback_text = traceback_text

    @classmethod
    def raised(cls, env_id: str, exc: Exception) -> "EnvFault":
        """The fault for `exc`, raised by the env and being handled now (its traceback kept)."""
        return cls(env_id, f"{type(exc).__name__}: {exc}", traceback.format_exc())

    def __str__(self) -> str:
        return f"environment {self.env_id} raised: {self.message}"


class EnvValueError(EnvFault):
    """The environment returned a value evolve cannot use (an observation of the wrong shape...)."""

    def __str__(self) -> str:
        return f"environment {self.env_id} {self.message}"
