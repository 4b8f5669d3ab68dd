"""evolve: neuroevolution of neural-network policies for Gymnasium environments.

The Python API (`evolve.api`), imported on first use so that `import evolve` stays cheap:

>>> import evolve
>>> cfg = evolve.make_config("cartpole", {"run.seed": 1})  # doctest: +SKIP
>>> run = evolve.run(cfg)                                  # doctest: +SKIP
>>> evolve.evaluate(run)["mean"]                           # doctest: +SKIP
"""

import importlib

TYPE_CHECKING = False  # typing itself is not imported: `import evolve` stays cheap

__version__ = "0.2.0"

_EXPORTS = {
    "make_config": "evolve.api",
    "run": "evolve.api",
    "resume": "evolve.api",
    "evaluate": "evolve.api",
    "plot": "evolve.api",
    "load_run": "evolve.core.results",
    "Run": "evolve.core.results",
    "Policy": "evolve.core.results",
    "Config": "evolve.config",
    "Reporter": "evolve.core.reporters",
    "ProgressLine": "evolve.core.reporters",
    "ProgressBar": "evolve.core.progressbar",
    "TensorBoard": "evolve.core.tensorboard",
    "Row": "evolve.core.history",
    "Outcome": "evolve.core.session",
    "Algorithm": "evolve.algorithms.base",
    "register": "evolve.algorithms",
    "setting": "evolve.config.fields",
    "check_algorithm": "evolve.algorithms.checker",
    "UsageError": "evolve.errors",
    "ArgumentError": "evolve.errors",
    "RunFailure": "evolve.errors",
}

if TYPE_CHECKING:
    from evolve.algorithms import register
    from evolve.algorithms.base import Algorithm
    from evolve.algorithms.checker import check_algorithm
    from evolve.api import evaluate, make_config, plot, resume, run
    from evolve.config import Config
    from evolve.config.fields import setting
    from evolve.core.history import Row
    from evolve.core.progressbar import ProgressBar
    from evolve.core.reporters import ProgressLine, Reporter
    from evolve.core.results import Policy, Run, load_run
    from evolve.core.session import Outcome
    from evolve.core.tensorboard import TensorBoard
    from evolve.errors import ArgumentError, RunFailure, UsageError


def __getattr__(name: str) -> object:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'evolve' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = [
    "Algorithm",
    "ArgumentError",
    "Config",
    "Outcome",
    "Policy",
    "ProgressBar",
    "ProgressLine",
    "Reporter",
    "Row",
    "Run",
    "RunFailure",
    "TensorBoard",
    "UsageError",
    "__version__",
    "check_algorithm",
    "evaluate",
    "load_run",
    "make_config",
    "plot",
    "register",
    "resume",
    "run",
    "setting",
]
