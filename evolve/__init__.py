"""evolve: neuroevolution of neural-network policies for Gymnasium environments.

The Python API (`evolve.api`), imported on first use so that `import evolve` stays cheap:

>>> import evolve
>>> cfg = evolve.make_config("cartpole", {"run.seed": 1})  # doctest: +SKIP
>>> run = evolve.run(cfg)                                  # doctest: +SKIP
>>> evolve.evaluate(run)["mean"]                           # doctest: +SKIP

Being the package that stands on top of all the others, it also plugs the built-in algorithms
(`evolve/algorithms/`) into the registry (`evolve.core.registry`), by where they live: the core
below them cannot import them, and every import of evolve runs this module first, so the registry
always holds them. A built-in algorithm is one module there and one line here; none is imported
before it is looked up.
"""

import importlib

from evolve.core.registry import ALGORITHMS as _ALGORITHMS
from evolve.core.registry import Flag as _Flag
from evolve.core.registry import Plot as _Plot
from evolve.version import __version__

TYPE_CHECKING = False  # the names below are imported on first use: `import evolve` stays cheap

_ALGORITHMS.declare("ga", "evolve.algorithms.ga:GeneticAlgorithm", compare=True)
_ALGORITHMS.declare(
    "neat",
    "evolve.algorithms.neat:NEAT",
    flags=(_Flag("--neat-config", "config_file", "FILE.ini", "a neat-python config file"),),
    plots=(
        _Plot(
            "species",
            "evolve.algorithms.neat.plots:species_figure",
            "members of each species per generation, stacked",
        ),
        _Plot(
            "network",
            "evolve.algorithms.neat.plots:network_figure",
            "the champion's network, its compiled links",
        ),
    ),
    compare=True,
)
_ALGORITHMS.declare("random", "evolve.algorithms.random_search:RandomSearch")
_ALGORITHMS.declare("reinforce", "evolve.algorithms.reinforce:Reinforce", compare=True)
_ALGORITHMS.declare("openai-es", "evolve.algorithms.openai_es:OpenAIES")
_ALGORITHMS.declare("pgpe", "evolve.algorithms.pgpe:PGPE")
_ALGORITHMS.declare("cma-es", "evolve.algorithms.cma_es:CMAES")
_ALGORITHMS.declare("ars", "evolve.algorithms.ars:ARS")
_ALGORITHMS.declare("ppo", "evolve.algorithms.ppo:PPO")

_EXPORTS = {
    "make_config": "evolve.api",
    "run": "evolve.api",
    "resume": "evolve.api",
    "evaluate": "evolve.api",
    "plot": "evolve.api",
    "export": "evolve.api",
    "load_policy": "evolve.runtime.policyfile",
    "LoadedPolicy": "evolve.runtime.policyfile",
    "PolicyFileError": "evolve.runtime.policyfile",
    "load_run": "evolve.core.results",
    "Run": "evolve.core.results",
    "Policy": "evolve.core.results",
    "Config": "evolve.config",
    "Reporter": "evolve.core.session",
    "ProgressLine": "evolve.core.reporters",
    "ProgressBar": "evolve.core.progressbar",
    "TensorBoard": "evolve.core.tensorboard",
    "Row": "evolve.core.history",
    "Outcome": "evolve.core.session",
    "Algorithm": "evolve.core.algorithm",
    "register": "evolve.core.registry",
    "setting": "evolve.config.fields",
    "check_algorithm": "evolve.checker",
    "Stop": "evolve.core.stop",
    "UsageError": "evolve.errors",
    "ArgumentError": "evolve.errors",
    "RunFailure": "evolve.errors",
}

if TYPE_CHECKING:
    from evolve.api import evaluate, export, make_config, plot, resume, run
    from evolve.checker import check_algorithm
    from evolve.config import Config
    from evolve.config.fields import setting
    from evolve.core.algorithm import Algorithm
    from evolve.core.history import Row
    from evolve.core.progressbar import ProgressBar
    from evolve.core.registry import register
    from evolve.core.reporters import ProgressLine
    from evolve.core.results import Policy, Run, load_run
    from evolve.core.session import Outcome, Reporter
    from evolve.core.stop import Stop
    from evolve.core.tensorboard import TensorBoard
    from evolve.errors import ArgumentError, RunFailure, UsageError
    from evolve.runtime.policyfile import LoadedPolicy, PolicyFileError, load_policy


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
    "LoadedPolicy",
    "Outcome",
    "Policy",
    "PolicyFileError",
    "ProgressBar",
    "ProgressLine",
    "Reporter",
    "Row",
    "Run",
    "RunFailure",
    "Stop",
    "TensorBoard",
    "UsageError",
    "__version__",
    "check_algorithm",
    "evaluate",
    "export",
    "load_policy",
    "load_run",
    "make_config",
    "plot",
    "register",
    "resume",
    "run",
    "setting",
]
