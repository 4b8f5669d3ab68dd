"""Resolving a config for its env and machine: target, episode limit, workers, chunking."""

import math
import os
from dataclasses import fields
from typing import TYPE_CHECKING

from evolve.config.plugins import algorithms
from evolve.config.sources import Sources
from evolve.config.validation import Config, selected_only_problems, starts_problems
from evolve.errors import UsageError

if TYPE_CHECKING:
    from evolve.envs import EnvInfo


def resolve(config: Config, origins: Sources | None = None) -> tuple[Config, "EnvInfo"]:
    """Fill in env-dependent defaults; checks the env exists and has supported spaces.

    Then the selected algorithm resolves what in its own section depends on the env and the
    other sections (`Algorithm.resolve_config`).
    Returns the resolved config and the env's description.
    """
    from evolve import envs
    from evolve.envs.lockstep import dynamics_used

    try:
        info = envs.describe(config.env.id, config.env.kwargs)
    except UsageError as exc:
        origin = origins.origin("env", "id") if origins else "config"
        raise UsageError(f"{origin}: env.id = {config.env.id!r}: {exc}") from exc
    if config.run.target is None:
        target = info.reward_threshold if info.reward_threshold is not None else math.inf
        config = config.replace("run", target=float(target))
    if config.env.max_episode_steps == 0:
        config = config.replace("env", max_episode_steps=info.max_episode_steps or 1000)
    if config.evaluation.workers == 0:
        config = config.replace("evaluation", workers=os.cpu_count() or 1)
    if config.evaluation.chunks_per_worker == 0:
        # A lockstep step of evolve's own dynamics costs a fixed time of numpy calls whatever its
        # size, so one big chunk per worker is fastest; a loop of sub-envs balances uneven episodes.
        vectorized = dynamics_used(info, config.evaluation.vector_env)[0] is not None
        config = config.replace("evaluation", chunks_per_worker=1 if vectorized else 4)
    selected_only_problems(config, origins)
    starts_problems(config, origins)
    name = config.run.algorithm
    plugin = algorithms()[name]
    settings = plugin.resolve_config(config.algorithm, config, info, origins)
    if settings != config.algorithm:  # validated as any value of the section is
        config = config.replace(
            name, **{f.name: getattr(settings, f.name) for f in fields(settings)}
        )
    return config, info
