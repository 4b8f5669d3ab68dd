"""A progress bar of a run for notebooks: `tqdm.auto`, a widget in Jupyter and text elsewhere.

>>> run = evolve.run(cfg, reporters=[evolve.ProgressBar()])  # doctest: +SKIP

The bar counts training env steps against `run.max_env_steps` where the run has an env-step
budget, generations against the generation limit otherwise; its rate and ETA are tqdm's own
(smoothed over the recent updates). A run that reaches its target ends before the bar fills.
"""

from typing import TYPE_CHECKING, Any

from evolve.core.history import Row
from evolve.core.reporters import Reporter

if TYPE_CHECKING:
    from evolve.core.session import Outcome, Session


class ProgressBar(Reporter):
    """A `tqdm.auto` bar over the run's budget, with best, mean and held-out return beside it.

    Args:
        **options: passed to `tqdm.auto.tqdm` (e.g. `file=`, `leave=False`, `desc=`).
    """

    def __init__(self, **options: Any) -> None:
        self.options = options
        self._bar: Any = None
        self._by_steps = False
        self._limit = 0

    def start_run(self, session: "Session") -> None:
        """Open the bar where the session starts (a resume: where its checkpoint left off)."""
        from tqdm.auto import tqdm

        p, run = session.progress, session.config.run
        self._by_steps, self._limit = run.max_env_steps > 0, run.generations
        total, done = (
            (run.max_env_steps, p.env_steps) if self._by_steps else (run.generations, p.generation)
        )
        options = {
            "desc": session.run_dir.name,
            "unit": " env steps" if self._by_steps else " gen",
            "unit_scale": self._by_steps,
            **self.options,
        }
        self._bar = tqdm(total=total, initial=done, **options)

    def end_generation(self, row: Row) -> None:
        """Advance the bar to the generation just recorded."""
        if self._bar is None:
            return
        held = {} if row.eval_return is None else {"held_out": f"{row.eval_return:.2f}"}
        postfix = {"best": f"{row.best:.2f}", "mean": f"{row.mean:.2f}", **held}
        if self._by_steps:
            postfix = {"gen": f"{row.generation + 1}/{self._limit}", **postfix}
        self._bar.set_postfix(postfix, refresh=False)
        done = row.env_steps if self._by_steps else row.generation + 1
        self._bar.update(min(done, self._bar.total) - self._bar.n)

    def end_run(self, outcome: "Outcome") -> None:
        """Close the bar."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
