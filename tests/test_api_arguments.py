"""The Python API's arguments: checked before anything is written, named as the API names them.

The CLI names the flag that set a value instead (`--episodes 0`), from the same error.
"""

import numpy as np
import pytest
from helpers import one_line_error, run_cli

import evolve
from evolve import ArgumentError

TINY = {"ga.pop_size": 4, "run.generations": 1, "evaluation.episodes": 1}


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A folder holding `one`, a finished one-generation CartPole run."""
    root = tmp_path_factory.mktemp("api")
    evolve.run(evolve.make_config(None, TINY), name="one", directory=root)
    return root


@pytest.mark.parametrize(
    "arguments, message",
    [
        ({"reporters": print}, "reporters=<built-in function print>: must be a sequence"),
        ({"reporters": [print, 3]}, "reporters=[<built-in function print>, 3]: 3 is neither"),
        ({"stop": True}, "stop=True: must be an evolve.core.signals.GracefulStop or None"),
        ({"directory": 5}, "directory=5: must be a path"),
        ({"name": "my run"}, "name='my run': a run name is letters, digits"),
    ],
)
def test_bad_run_arguments_are_refused_before_the_run_directory_is_made(
    tmp_path, arguments, message
):
    cfg = evolve.make_config(None, TINY)
    with pytest.raises(ArgumentError) as error:
        evolve.run(cfg, **{"name": "p3", "directory": tmp_path, **arguments})
    assert str(error.value).startswith(message)
    assert list(tmp_path.iterdir()) == []
    assert evolve.run(cfg, name="p3", directory=tmp_path, reporters=[print]).name == "p3"


def test_a_config_that_is_not_one_is_refused(tmp_path):
    with pytest.raises(ArgumentError, match=r"^config=\{'ga.pop_size': 4\}: must be an evolve"):
        evolve.run({"ga.pop_size": 4}, directory=tmp_path)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda run: evolve.evaluate(policy="basic", episodes=0), "episodes=0: must be >= 1"),
        (lambda run: evolve.evaluate(policy="basic", seed=-1), "seed=-1: must be >= 0"),
        (lambda run: evolve.evaluate(policy="basic", episodes=2.0), "episodes=2.0: must be an"),
        (lambda run: evolve.evaluate(policy="basic", episodes=True), "episodes=True: must be an"),
        (lambda run: evolve.evaluate(policy="nope"), "policy='nope': unknown baseline"),
        (lambda run: evolve.evaluate(run, env="Acrobot-v1"), "env='Acrobot-v1': run one was"),
        (lambda run: evolve.evaluate(), "evaluate takes a run or a policy= (one of them)"),
        (lambda run: evolve.resume(run, generations=0), "generations=0: must be >= 1"),
        (lambda run: evolve.resume(run, workers=np.True_), "workers=np.True_: must be an integer"),
        (lambda run: evolve.resume(run, backend="gpu"), "backend='gpu': must be one of serial"),
        (lambda run: evolve.resume(run, reporters=print), "reporters=<built-in function print>"),
        (lambda run: evolve.plot([run], aggregate=1), "aggregate=1: must be true or false"),
        (lambda run: evolve.plot([run], out="f.jpg"), "out='f.jpg': unknown format '.jpg'"),
        (lambda run: evolve.plot(run), "runs="),
    ],
)
def test_api_errors_name_the_parameter_not_a_flag(saved, call, message):
    before = (saved / "one" / "history.csv").read_text()
    with pytest.raises(evolve.UsageError) as error:
        call(saved / "one")
    assert str(error.value).startswith(message) and "--" not in str(error.value)
    assert (saved / "one" / "history.csv").read_text() == before


@pytest.mark.parametrize(
    "args, line",
    [
        (["evaluate", "--policy", "basic", "--seed", "-1"], "--seed -1: must be >= 0"),
        (["evaluate", "one", "--env", "Acrobot-v1"], "--env Acrobot-v1: run one was evolved on"),
        (["resume", "one", "--generations", "0"], "--generations 0: must be >= 1"),
        (["replay", "one", "--fps", "0"], "--fps 0: must be >= 1"),
        (["plot", "one", "--out", "my plot.jpg"], "--out 'my plot.jpg': unknown format '.jpg'"),
    ],
)
def test_the_cli_names_the_flag_of_the_same_errors(saved, args, line):
    result = run_cli(*args, "--dir", saved, cwd=saved)
    assert one_line_error(result).startswith(f"evolve: error: {line}")


def test_numpy_integers_and_bools_stand_for_pythons(saved):
    cfg = evolve.make_config(
        None,
        {
            "run.seed": np.int64(3),
            "ga.pop_size": np.uint16(4),
            "policy.stochastic": np.True_,
            "policy.hidden": np.array([4, 2]).tolist() + [np.int32(3)],
            "ga.sigma": np.float32(0.25),
        },
    )
    assert (cfg.run.seed, cfg.algorithm.pop_size, cfg.policy.stochastic) == (3, 4, True)
    assert cfg.policy.hidden == (4, 2, 3) and cfg.algorithm.sigma == 0.25
    assert all(type(v) in (int, bool, float) for v in (cfg.run.seed, cfg.policy.stochastic))
    result = evolve.evaluate(policy="basic", episodes=np.int64(3), seed=np.uint8(1))
    assert (result["episodes"], result["seed"]) == (3, 1) and type(result["episodes"]) is int
    assert evolve.resume(saved / "one", generations=np.int64(2)).outcome.generations == 2
    for key, value in (("run.seed", np.True_), ("ga.pop_size", np.float64(4.0))):
        with pytest.raises(evolve.UsageError, match="must be an integer"):
            evolve.make_config(None, {key: value})


def test_env_keyword_arguments_take_numpy_scalars_and_refuse_what_toml_cannot_write(tmp_path):
    overrides = {**TINY, "env.id": "Pendulum-v1", "env.kwargs.g": np.float32(9.5)}
    run = evolve.run(evolve.make_config(None, overrides), name="kw", directory=tmp_path)
    assert evolve.load_run(run.path).config.env.kwargs == {"g": 9.5}  # its config.toml reads back
    for table, problem in (({"a b": 1}, "keys must be names"), ({"g": None}, "values must be")):
        with pytest.raises(evolve.UsageError, match=problem):
            evolve.make_config(None, {"env.id": "Pendulum-v1", "env.kwargs": table})
