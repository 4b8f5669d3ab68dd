"""An algorithm of your own: a (1 + lambda) hill climber, registered and run like a built-in one.

    python examples/custom_algorithm.py

`evolve.register` makes its `Settings` the `[hill]` config section and `hill` a value of
`run.algorithm`; its runs checkpoint, resume and evaluate like any other, and
`evolve.check_algorithm(HillClimber)` runs the contract every built-in algorithm passes.
"""

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import evolve


@dataclass(frozen=True)
class HillSettings:
    """The `[hill]` section."""

    pop_size: int = evolve.setting(16, low=2, doc="mutants of the incumbent per generation")
    sigma: float = evolve.setting(0.5, above=0.0, doc="std of the mutations")


class HillClimber(evolve.Algorithm):
    """Mutants of the best parameters so far; the incumbent is the champion (`center`)."""

    name = "hill"
    Settings = HillSettings

    def __init__(self, settings, representation, rng) -> None:
        super().__init__(settings, representation, rng)
        self.best = np.zeros(representation.n_params)
        self.best_fitness = -np.inf
        self.mutants = self._mutate()

    def _mutate(self) -> np.ndarray:
        noise = self.rng.standard_normal((self.settings.pop_size, len(self.best)))
        return (self.best + self.settings.sigma * noise).astype(np.float32)

    def ask(self) -> np.ndarray:
        """The mutants to evaluate, one row of policy parameters each."""
        return self.mutants

    def center(self) -> np.ndarray:
        """The incumbent, evaluated beside the mutants: the only candidate that can be champion."""
        return self.best.astype(np.float32)[None]

    def tell(self, fitness: np.ndarray, evaluation=None) -> None:
        """Keep the best mutant if it beats the incumbent, then draw the next mutants."""
        valid = np.where(np.isnan(fitness), -np.inf, fitness)  # NaN: a failed candidate
        if valid.max() > self.best_fitness:
            self.best = self.mutants[int(valid.argmax())].astype(float)
            self.best_fitness = float(valid.max())
        self.mutants = self._mutate()

    def state(self):
        """What the next `ask` depends on: the random generator, the incumbent, the mutants."""
        arrays, meta = super().state()
        return {**arrays, "best": self.best, "mutants": self.mutants}, {
            **meta,
            "best_fitness": self.best_fitness,
        }

    def restore(self, arrays, meta) -> None:
        """Return to a saved `state()` (a resume, or a check of the contract)."""
        super().restore(arrays, meta)
        self.best, self.mutants = arrays["best"], arrays["mutants"]
        self.best_fitness = float(meta["best_fitness"])


def main(directory: str | Path = "populations", overrides: dict | None = None) -> evolve.Run:
    """Register the hill climber and solve CartPole-v1 with it."""
    evolve.register(HillClimber)
    cfg = evolve.make_config(None, {"run.algorithm": "hill", **(overrides or {})})
    run = evolve.run(cfg, directory=directory)
    print(f"{run.path}: {run.outcome.reason} after {run.outcome.generations} generations")
    return run


if __name__ == "__main__":
    main(*sys.argv[1:2])
