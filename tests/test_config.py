import math
from pathlib import Path

import fake_envs  # noqa: F401  (registers the test envs)
import pytest

from evolve import config
from evolve.errors import UsageError


def build(table=None, **sets):
    sources = config.Sources()
    sources.add_table(table or {}, "test.toml")
    for text in sets.get("assignments", []):
        sources.apply(text)
    return config.build(sources), sources


def error_of(table=None, assignments=()):
    with pytest.raises(UsageError) as info:
        cfg, sources = build(table, assignments=list(assignments))
        config.resolve(cfg, sources)
    message = str(info.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize(
    "table, expected",
    [
        ({"nope": {"a": 1}}, "test.toml: unknown section [nope]"),
        ({"ga": {"sigmaa": 0.1}}, "test.toml: ga.sigmaa = 0.1: unknown key"),
        ({"ga": {"pop_size": "ten"}}, "ga.pop_size = 'ten': must be an integer"),
        ({"ga": {"pop_size": 10.5}}, "ga.pop_size = 10.5: must be an integer"),
        ({"ga": {"pop_size": True}}, "ga.pop_size = True: must be an integer"),
        ({"ga": {"sigma": math.nan}}, "ga.sigma = nan: must be a number, not NaN"),
        ({"ga": {"sigma": math.inf}}, "ga.sigma = inf: must be finite"),
        ({"ga": {"sigma": -0.1}}, "ga.sigma = -0.1: must be >= 0.0"),
        ({"ga": {"pop_size": 0}}, "ga.pop_size = 0: must be >= 2"),
        ({"evaluation": {"episodes": 0}}, "evaluation.episodes = 0: must be >= 1"),
        ({"ga": {"crossover": 1.5}}, "ga.crossover = 1.5: must be <= 1.0"),
        ({"ga": {"truncation": 0.0}}, "ga.truncation = 0.0: must be > 0.0"),
        ({"ga": {"elite": 10, "pop_size": 10}}, "ga.elite = 10: must be less than pop_size"),
        ({"policy": {"activation": "sigmoid"}}, "policy.activation = 'sigmoid': must be one of"),
        ({"policy": {"hidden": [8, 0]}}, "policy.hidden = [8, 0]: each item must be >= 1"),
        ({"policy": {"hidden": 8}}, "policy.hidden = 8: must be a list of integers"),
        ({"policy": {"stochastic": 1}}, "policy.stochastic = 1: must be true or false"),
        ({"run": {"algorithm": "cmaes"}}, "run.algorithm = 'cmaes': unknown algorithm (known: ga,"),
        (
            {"run": {"eval_episodes": 10, "eval_block": 3}},
            "run.eval_block = 3: must divide eval_episodes",
        ),
        ({"run": {"seed": -1}}, "run.seed = -1: must be >= 0"),
        (
            {"policy": {"obs_clip": 5.0}},
            "test.toml: policy.obs_clip = 5.0: clips standardised observations: "
            "set normalize_obs = true too",
        ),
        ({"env": {"id": "NoSuchEnv-v0"}}, "test.toml: env.id = 'NoSuchEnv-v0'"),
        ({"env": {"id": "fake_envs:DictObs-v0"}}, "observation space Dict"),
        (
            {"env": {"id": "fake_envs:EmptyObs-v0"}},
            "test.toml: env.id = 'fake_envs:EmptyObs-v0': observation space Box([], [], (0,), "
            "float32) is not supported (it has no values: a policy needs one)",
        ),
        (
            {"env": {"id": "fake_envs:MultiBinaryAct-v0"}},
            "action space MultiBinary(3) is not supported",
        ),
        ({"env": {"id": "no_such_module:Env-v0"}}, "cannot import module 'no_such_module'"),
        ({"env": {"id": "CartPole-v1", "kwargs": {"bogus": 1}}}, "bad env keyword arguments"),
        ({"run": 3}, "test.toml: run = 3: expected a [section] of keys"),
    ],
)
def test_each_class_of_bad_value_is_one_line_naming_source_key_and_value(table, expected):
    assert expected in error_of(table)


def test_set_overrides_name_the_flag():
    message = error_of(assignments=["ga.sigma=-2"])
    assert message.startswith("--set ga.sigma=-2: ga.sigma = -2: must be >= 0.0")
    with pytest.raises(UsageError, match="expected SECTION.KEY=VALUE"):
        config.parse_assignment("sigma")


def test_later_sources_win_and_nested_kwargs_merge():
    cfg, _ = build(
        {"env": {"kwargs": {"a": 1}}, "ga": {"sigma": 0.3}},
        assignments=["ga.sigma=0.2", "env.kwargs.b=2"],
    )
    assert cfg.algorithm.sigma == 0.2
    assert cfg.env.kwargs == {"a": 1, "b": 2}


def test_resolve_fills_env_defaults():
    cfg, sources = build({})
    resolved, info = config.resolve(cfg, sources)
    assert resolved.run.target == 475.0 and resolved.env.max_episode_steps == 500
    assert resolved.evaluation.workers >= 1 and info.obs_dim == 4
    no_threshold, _ = config.resolve(build({"env": {"id": "Pendulum-v1"}})[0])
    assert math.isinf(no_threshold.run.target)


@pytest.mark.parametrize("preset", config.preset_names())
def test_presets_resolve_and_round_trip_through_toml(preset, tmp_path: Path):
    sources = config.load_source(preset)
    resolved, _ = config.resolve(config.build(sources), sources)
    path = tmp_path / "config.toml"
    path.write_text(config.dumps(resolved))
    again = config.load_file(path)
    assert again.run == resolved.run and again.env == resolved.env
    assert again.policy == resolved.policy and again.evaluation == resolved.evaluation
    assert again.algorithm == resolved.algorithm


def test_round_trip_keeps_kwargs_inf_and_strings(tmp_path: Path):
    cfg, _ = build(
        {
            "run": {"target": math.inf},
            "env": {"id": "CartPole-v1", "kwargs": {"sutton_barto_reward": True}},
        }
    )
    path = tmp_path / "c.toml"
    path.write_text(config.dumps(cfg))
    again = config.load_file(path)
    assert again.env.kwargs == {"sutton_barto_reward": True} and math.isinf(again.run.target)


def test_sources_name_bad_files(tmp_path: Path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[ga\n")
    with pytest.raises(UsageError, match="bad.toml: invalid TOML"):
        config.load_source(str(bad))
    with pytest.raises(UsageError, match="missing.toml: no such file"):
        config.load_source(str(tmp_path / "missing.toml"))
    with pytest.raises(UsageError, match="neither a config file nor a preset"):
        config.load_source("no-such-preset")
