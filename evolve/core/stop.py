"""Why a run stopped: `Stop`, whose values are the words checkpoints and outcomes have always held.

A `StrEnum`, so a checkpoint's `finished` field and `Outcome.reason` print, compare and serialise
as those words (`Stop.SOLVED == "solved"`); a saved run's files keep their exact bytes.
"""

from enum import StrEnum


class Stop(StrEnum):
    """Why a run stopped (or, in a checkpoint's `finished`, why it cannot go on)."""

    SOLVED = "solved"  # the held-out return reached the target
    GENERATION_LIMIT = "generation limit"  # `run.generations` done (a resume may raise it)
    STEP_BUDGET = "env-step budget"  # `run.max_env_steps` spent
    INTERRUPTED = "interrupted"  # a stop signal (Ctrl-C, SIGTERM)
    STOPPED = "stopped by a reporter"  # a reporter's `end_generation` returned False

    @classmethod
    def spelled(cls, text: str) -> "Stop | None":
        """The member whose value is `text`, or None for any other text (`""` among them).

        >>> Stop.spelled("solved"), Stop.spelled("")
        (<Stop.SOLVED: 'solved'>, None)
        """
        try:
            return cls(text)
        except ValueError:
            return None
