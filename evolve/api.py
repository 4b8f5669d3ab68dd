"""The Python API: everything the `evolve` command does, as calls a notebook can make.

>>> import evolve
>>> cfg = evolve.make_config("cartpole", {"run.seed": 1, "ga.pop_size": 50})  # doctest: +SKIP
>>> run = evolve.run(cfg, name="cp1", reporters=[lambda row: row.best < 500])  # doctest: +SKIP
>>> run.outcome.reason, run.history["best"][-1]                                 # doctest: +SKIP
>>> evolve.evaluate(run, episodes=100)["mean"]                                  # doctest: +SKIP
>>> run = evolve.resume("populations/cp1", generations=40)                      # doctest: +SKIP
>>> fig = evolve.plot([run], x="env_steps")                                     # doctest: +SKIP

`make_config` validates (a bad value raises `UsageError` naming the key and the value) and
resolves the config for its env; `run` and `resume` write the run directory, as `evolve run` and
`evolve resume` do; `evaluate` returns what `evolve evaluate --json` prints. A reporter (an
`evolve.Reporter`, or a function of each generation's `Row`) sees every generation and stops the
run by returning False.
"""

import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from evolve.config import Config, Sources, build, load_source, resolve, saved_sources
from evolve.config.fields import argument
from evolve.core import rundir
from evolve.core.history import Row
from evolve.core.reporters import as_reporters
from evolve.core.results import Run, load_run, saved_champion, saved_config
from evolve.core.session import Reporter
from evolve.errors import ArgumentError, UsageError

if TYPE_CHECKING:
    import numpy as np
    from matplotlib.figure import Figure

    from evolve.core.algorithm import Algorithm
    from evolve.core.signals import GracefulStop
    from evolve.envs import EnvInfo
    from evolve.evaluation import Evaluator
    from evolve.policies.base import Actor

PathLike = str | os.PathLike[str]
ReporterLike = Reporter | Callable[[Row], bool | None]
DEFAULT_DIR = "populations"


def add_overrides(sources: Sources, overrides: Mapping[str, Any], origin: str) -> None:
    """Set `{"section.key": value}` overrides (`env.kwargs.NAME` sets one env keyword)."""
    for name, value in overrides.items():
        parts = str(name).split(".")
        if len(parts) < 2 or not all(parts):
            raise UsageError(f"{origin}: {name!r}: expected SECTION.KEY")
        section, key = parts[0], parts[1]
        for inner in reversed(parts[2:]):
            value = {inner: value}
        current = sources.values.get((section, key))
        if isinstance(value, dict) and isinstance(current, dict):
            value = {**current, **value}
        sources.set(section, key, value, origin)


def config_from_sources(sources: Sources) -> Config:
    """The validated config of raw sources, resolved for its env and this machine."""
    return resolve(build(sources), sources)[0]


def make_config(
    source: PathLike | None = None, overrides: Mapping[str, Any] | None = None
) -> Config:
    """A validated config, resolved for its env and this machine.

    Args:
        source: a preset name (`evolve.config.preset_names()`) or a TOML file; None: `cartpole`.
        overrides: values by `"section.key"`, e.g. `{"env.id": "Acrobot-v1", "ga.sigma": 0.05}`.

    Raises:
        UsageError: a bad file, section, key or value (the message names it).
    """
    sources = load_source(source)
    add_overrides(sources, overrides or {}, "overrides")
    return config_from_sources(sources)


def _as_config(config: Config | PathLike | None) -> tuple[Config, "EnvInfo"]:
    if not isinstance(config, Config):
        if not (config is None or isinstance(config, (str, os.PathLike))):
            raise ArgumentError(
                "config", config, "must be an evolve.Config, a preset name or a TOML file"
            )
        config = make_config(config)
    return resolve(config)


def _path(parameter: str, value: object) -> Path:
    """A path argument as a `Path`; `ArgumentError` for anything else."""
    if not isinstance(value, (str, os.PathLike)):
        raise ArgumentError(parameter, value, "must be a path")
    return Path(value)


def _session_arguments(reporters: object, stop: object) -> list[Reporter]:
    """`reporters=` and `stop=` of `run` and `resume`, checked before anything is written."""
    from evolve.core.signals import GracefulStop

    if stop is not None and not isinstance(stop, GracefulStop):
        raise ArgumentError("stop", stop, "must be an evolve.core.signals.GracefulStop or None")
    return as_reporters(reporters)


def run(
    config: Config | PathLike | None = None,
    *,
    name: str | None = None,
    directory: PathLike = DEFAULT_DIR,
    reporters: Sequence[ReporterLike] = (),
    stop: "GracefulStop | None" = None,
) -> Run:
    """Run a config (or a preset or TOML file) in a new run directory until it stops.

    Args:
        config: a `Config` (see `make_config`), a preset name or a TOML file; None: `cartpole`.
        name: the run directory's name (default: env, algorithm, seed and time, made unique).
        directory: where run directories live.
        reporters: see each generation; one returning False stops the run.
        stop: stops the run gracefully on a signal (the CLI's Ctrl-C handling).

    Returns:
        The run, read back, with its `outcome`.
    """
    from evolve.core.memory import check_fits
    from evolve.core.runner import execute

    if name is not None:
        rundir.check_name(name)
    parent = _path("directory", directory)
    checked = _session_arguments(reporters, stop)
    cfg, info = _as_config(config)
    check_fits(cfg, info)  # all before the run directory is made
    default = rundir.default_name(cfg.env.id, cfg.run.algorithm, cfg.run.seed)
    run_dir = rundir.create(parent, name, default)
    outcome = execute(cfg, info, run_dir, checked, stop)
    result = load_run(run_dir)
    result.outcome = outcome
    return result


def _run_dir(run: "Run | PathLike") -> Path:
    path = run.path if isinstance(run, Run) else _path("run", run)
    return rundir.find(path.parent, path.name)


def resume(
    run: "Run | PathLike",
    *,
    generations: int | None = None,
    workers: int | None = None,
    backend: str | None = None,
    ray_address: str | None = None,
    reporters: Sequence[ReporterLike] = (),
    stop: "GracefulStop | None" = None,
) -> Run:
    """Continue a saved run from its newest intact checkpoint.

    Args:
        run: the run, or its directory.
        generations: continue until this generation (default: the run's saved limit).
        workers: worker processes this time (results do not depend on it).
        backend: `serial`, `process` or `ray` this time (results do not depend on it).
        ray_address: with `ray`, the cluster to join.
        reporters: see each generation; one returning False stops the run.
        stop: stops the run gracefully on a signal.

    Returns:
        The run, read back, with its `outcome`.
    """
    from evolve.config.sections import COMMON, check_value
    from evolve.core.runner import execute
    from evolve.envs import check_saved_env

    changes = {
        ("run", "generations"): generations,
        ("evaluation", "workers"): workers,
        ("evaluation", "backend"): backend,
        ("evaluation", "ray_address"): ray_address,
    }
    checked = _session_arguments(reporters, stop)
    run_dir = _run_dir(run)
    path = run_dir / rundir.CONFIG_FILE
    sources = saved_sources(path)
    for (section, key), value in changes.items():
        if value is not None:
            try:
                value = check_value(COMMON[section], section, key, value)
            except ValueError as exc:
                raise ArgumentError(key, value, str(exc)) from None
            sources.set(section, key, value, f"{key}={value!r}")
    saved = build(sources)
    check_saved_env(saved.env.id, run_dir.name)
    cfg, info = resolve(saved, sources)
    outcome = execute(cfg, info, run_dir, checked, stop, resume=True)
    result = load_run(run_dir)
    result.outcome = outcome
    return result


def _named_env(env: str, kwargs: dict[str, Any] | None = None) -> "EnvInfo":
    from evolve.envs import describe

    try:
        return describe(env, kwargs)
    except UsageError as exc:
        raise ArgumentError("env", env, str(exc)) from exc


def _other_policy(policy: object, env: str | None) -> tuple["Actor", "EnvInfo", str, int]:
    """The actor of a baseline's name, a policy file or a function; its env, label, step limit.

    A policy file plays its run's env (keywords included) to the run's step limit; a baseline
    or a function, the named env to its own limit (1000 steps if it has none).
    """
    from evolve.envs import check_saved_env
    from evolve.policies import baselines
    from evolve.runtime import policyfile

    if isinstance(policy, (str, os.PathLike)) and Path(policy).suffix == ".npz":
        try:
            policy = policyfile.load_policy(policy)
        except policyfile.PolicyFileError as exc:
            raise UsageError(str(exc)) from None
    if isinstance(policy, str):
        info = _named_env(env or "CartPole-v1")
        steps = info.max_episode_steps or 1000
        return baselines.baseline(policy, info), info, f"baseline {policy}", steps
    if not callable(policy):
        raise ArgumentError("policy", policy, "must be a baseline's name, a .npz or a callable")
    loaded = policy if isinstance(policy, policyfile.LoadedPolicy) else None
    if loaded is not None and env is not None and env != loaded.env:
        raise ArgumentError("env", env, f"the policy file was evolved on {loaded.env}")
    if env is None and loaded is None:
        raise ArgumentError("env", env, "must name the env a callable policy plays")
    if loaded is not None:
        check_saved_env(loaded.env, str(loaded.path), saved="policy file")
        info = _named_env(loaded.env, loaded.env_kwargs)
        label, steps = f"policy file {loaded.path}", loaded.max_episode_steps
    else:
        info = _named_env(str(env))
        label = f"policy {getattr(policy, '__name__', type(policy).__name__)}"
        steps = info.max_episode_steps or 1000
    return baselines.FunctionActor(policy, label), info, label, steps


def evaluate(
    run: "Run | PathLike | None" = None,
    *,
    policy: "str | Callable[[Any], Any] | None" = None,
    env: str | None = None,
    episodes: int = 100,
    seed: int = 0,
    episode_returns: bool = False,
) -> dict[str, Any]:
    """Play a run's champion (or another policy) greedily on fresh seeded episodes.

    Args:
        run: the run, or its directory (or None, with `policy`).
        policy: instead of a run, a baseline policy's name (`basic`: CartPole's classic rule), a
            policy file (`.npz`, see `evolve.load_policy`), or any function of a batch of raw
            observations `(n, obs_dim)` returning their `n` actions (as SB3's
            `evaluate_policy` plays a model).
        env: the env (default: the run's or the policy file's; CartPole-v1 for a baseline;
            needed for a function); must be the run's or the policy file's.
        episodes: how many episodes.
        seed: picks the episodes (`evolve.core.seeding.evaluate_episode_seeds`).
        episode_returns: add `returns`, the list of each episode's return (as SB3's
            `return_episode_rewards`).

    Returns:
        What `evolve evaluate --json` prints: `env`, `policy`, `episodes`, `seed`, `mean`,
        `std`, `min`, `max`, `threshold` and `solved` (the mean reaches the env's threshold);
        and `returns` with `episode_returns`.
    """
    import numpy as np

    from evolve.core import seeding
    from evolve.envs import import_env_module, lockstep
    from evolve.evaluation.rollout import play
    from evolve.policies.baselines import FunctionActor

    episodes = argument("episodes", episodes, int, low=1)
    seed = argument("seed", seed, int, low=0)
    episode_returns = argument("episode_returns", episode_returns, bool)
    if env is not None:
        argument("env", env, str)
    if (run is None) == (policy is None):
        raise UsageError("evaluate takes a run or a policy= (one of them)")
    obs_filter: Callable[[np.ndarray], np.ndarray] | None
    if run is None:
        actor, info, label, max_steps = _other_policy(policy, env)
        obs_filter = _unfiltered if isinstance(actor, FunctionActor) else None
    else:
        run_dir = _run_dir(run)
        if env is not None:  # named by the user: its module may be imported
            import_env_module(env)
        cfg, info = saved_config(run_dir)
        if env is not None and env != cfg.env.id:
            raise ArgumentError("env", env, f"run {run_dir.name} was evolved on {cfg.env.id}")
        best = saved_champion(run_dir, cfg, info)
        actor, obs_filter = best.actor, best.obs_filter
        max_steps = cfg.env.max_episode_steps
        label = f"champion of {run_dir.name}"
    seeds = seeding.evaluate_episode_seeds(seed, episodes)
    steps = lockstep.open_lockstep(info, max_steps, use_vector_env=True)
    played = play(actor, steps, seeds, obs_filter=obs_filter)
    if played.failed[0]:
        raise UsageError(f"{label} failed on {info.id}: {played.reasons[0]}")
    returns = played.returns[0]
    with np.errstate(over="ignore", invalid="ignore"):
        stats = {name: float(getattr(returns, name)()) for name in ("mean", "std", "min", "max")}
    if not all(map(math.isfinite, stats.values())):  # finite returns whose sum is not
        raise UsageError(f"{label} failed on {info.id}: its returns overflow ({stats})")
    threshold = info.reward_threshold
    result = {
        "env": info.id,
        "policy": label,
        "episodes": episodes,
        "seed": seed,
        **stats,
        "threshold": threshold,
        "solved": bool(threshold is not None and stats["mean"] >= threshold),
    }
    return {**result, "returns": returns.tolist()} if episode_returns else result


def _unfiltered(observations: "np.ndarray") -> "np.ndarray":
    """Observations as the env gives them: what a function of observations is handed."""
    return observations


def export(run: "Run | PathLike", out: PathLike) -> dict[str, Any]:
    """Write a run's champion as a policy file (`.npz`), which `load_policy` runs with numpy alone.

    Args:
        run: the run, or its directory.
        out: the file to write (atomically; its folder is made if needed).

    Returns:
        The file's metadata (see `evolve.runtime.policyfile`).
    """
    from evolve.core import export as exporting

    return exporting.write(_run_dir(run), _path("out", out))


def open_evaluator(config: Config, **evaluation: Any) -> "Evaluator":
    """The evaluator a run of `config` uses, for evaluating candidates without a session.

    Use it as a context manager (its workers stop at the end). `evaluation` overrides keys of the
    `[evaluation]` section, e.g. `backend="serial"` or `chunks_per_worker=4`.

    >>> with evolve.api.open_evaluator(cfg, backend="serial") as evaluator:  # doctest: +SKIP
    ...     algorithm = evolve.api.new_algorithm(cfg, evaluator)
    ...     fitness = evaluator.evaluate(algorithm.ask(), [0, 1, 2]).fitness
    """
    from evolve.core import runner

    return runner.open_evaluator(
        *resolve(config.replace("evaluation", **evaluation) if evaluation else config)
    )


def new_algorithm(config: Config, evaluator: "Evaluator") -> "Algorithm":
    """A fresh instance of the config's algorithm, seeded as a run of it is."""
    from evolve.core import selected

    return selected.new_algorithm(config, evaluator.setup.representation)


def plot(
    runs: "Sequence[Run | PathLike]",
    *,
    x: str = "generation",
    aggregate: bool = False,
    out: PathLike | None = None,
) -> "Figure":
    """Fitness curves of runs as a matplotlib Figure (Agg canvas, no pyplot); saved if `out`.

    See `evolve.viz.plotting.figure` for what is drawn; `out` takes .png, .svg or .pdf.
    """
    from evolve import style
    from evolve.viz import plotting

    aggregate = argument("aggregate", aggregate, bool)
    if out is not None:
        style.check_out(out)
    if isinstance(runs, (str, os.PathLike, Run)) or not isinstance(runs, Sequence):
        raise ArgumentError("runs", runs, "must be a sequence of runs or run directories")
    fig = plotting.figure([_run_dir(r) for r in runs], x=x, aggregate=aggregate)
    if out is not None:
        style.save(fig, out)
    return fig


__all__ = [
    "add_overrides",
    "config_from_sources",
    "evaluate",
    "export",
    "load_run",
    "load_source",
    "make_config",
    "new_algorithm",
    "open_evaluator",
    "plot",
    "resume",
    "run",
]
