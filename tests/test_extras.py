"""Envs of an optional extra (Box2D, MuJoCo) when it is not installed: one line with the hint.

The extras are hidden from the CLI's subprocess (`helpers.without_modules`), so the tests hold
whether or not they are installed here.
"""

import pytest
from helpers import one_line_error, run_cli, without_modules

import evolve

MUJOCO = "MuJoCo is not installed: pip install 'evolve-gym[mujoco]'"
BOX2D = "Box2D is not installed: pip install 'evolve-gym[box2d]'"


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A populations folder with `hopper`, a run saved on Hopper-v5 (made as a CartPole run)."""
    root = tmp_path_factory.mktemp("extras")
    cartpole = evolve.make_config(None, {"run.generations": 1, "ga.pop_size": 4})
    config = (
        evolve.run(cartpole, name="hopper", directory=root / "populations").path / "config.toml"
    )
    config.write_text(config.read_text().replace('id = "CartPole-v1"', 'id = "Hopper-v5"'))
    return root


@pytest.mark.parametrize(
    "args, expected",
    [
        (["run", "hopper"], f"preset hopper: env.id = 'Hopper-v5': {MUJOCO}"),
        (["run", "halfcheetah"], f"preset halfcheetah: env.id = 'HalfCheetah-v5': {MUJOCO}"),
        (["run", "--env", "Walker2d-v5"], f"--env: env.id = 'Walker2d-v5': {MUJOCO}"),
        (["evaluate", "--policy", "basic", "--env", "Hopper-v5"], f"--env Hopper-v5: {MUJOCO}"),
        (["evaluate", "hopper"], MUJOCO),
        (["resume", "hopper"], MUJOCO),
        (["replay", "hopper"], MUJOCO),
        (["run", "lunarlander"], f"preset lunarlander: env.id = 'LunarLander-v3': {BOX2D}"),
        (["run", "--env", "BipedalWalker-v3"], f"--env: env.id = 'BipedalWalker-v3': {BOX2D}"),
        (["evaluate", "--policy", "basic", "--env", "LunarLander-v3"], BOX2D),
    ],
)
def test_an_env_whose_extra_is_missing_is_one_line_with_the_install_hint(
    saved, tmp_path, args, expected
):
    env = without_modules(tmp_path / "shims", "mujoco", "Box2D")
    line = one_line_error(run_cli(*args, cwd=saved, env=env))
    assert line.startswith("evolve: error: ") and line.endswith(expected)
