"""The two kinds of failure a user is told about in one line.

`UsageError` is the user's to fix (bad flag, config value, run name): exit 2.
`RunFailure` stopped a run that was set up correctly (an env that raised, a worker that kept dying,
a disk that filled up): exit 1.
"""

import traceback


class UsageError(Exception):
    """Bad usage, bad configuration or a bad/missing run: exit code 2, one line on stderr."""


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
