"""The built-in algorithms: plug-ins that stand on the core's interface (`evolve.core.algorithm`).

One module or subpackage each (`ga`, `random_search`, `reinforce/`, `neat/`, and the evolution
strategies `openai_es`, `pgpe`, `ars` over `antithetic`, and `cma_es`), with the optimisers some of
them share (`optimizers`). Nothing below imports them: the package on top (`evolve/__init__.py`)
declares each to the registry by where it lives, and the registry imports it when it is looked up.
"""
