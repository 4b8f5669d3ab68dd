"""`evaluation.starts`: which candidates share episode starts, its defaults, and what a run keeps.

The invariances (workers, chunking, resume, process backend) of every setting are the contract's
(`test_algorithms.py::test_contract`, per algorithm and setting); the Ray backend's are in
`test_ray.py`.
"""

import numpy as np
import pytest
from helpers import TINY, as_flags, config_from_flags, history, run_cli, usage_error

import evolve
from evolve.config import resolve
from evolve.config.sections import playable_starts
from evolve.core import seeding, selected, starts
from evolve.core.algorithm import Algorithm
from evolve.core.registry import ALGORITHMS
from evolve.core.session import generation_inputs
from evolve.evaluation import Evaluator

ARS = {
    "run.algorithm": "ars",
    "ars.directions": 4,
    "ars.top_directions": 2,
    "evaluation.episodes": 5,
}


def inputs(overrides, generation=3):
    """The config, its workers' setup, and a generation's candidates, asked count and seeds."""
    cfg, info = resolve(evolve.make_config(None, overrides))
    setup = selected.setup_for(cfg, info)
    algorithm = selected.new_algorithm(cfg, setup.representation)
    batch, asked, seeds, _ = generation_inputs(cfg, algorithm, generation, None)
    return setup, batch, asked, seeds


@pytest.mark.parametrize(
    "name, expected",
    [
        ("ars", "own"),
        ("openai-es", "own"),
        ("pgpe", "own"),
        ("cma-es", "own"),
        ("ga", "shared"),
        ("neat", "shared"),
        ("random", "shared"),
        ("reinforce", "shared"),
    ],
)
def test_the_default_is_the_algorithms_and_a_source_overrides_it(name, expected):
    assert ALGORITHMS[name].starts == expected
    assert evolve.make_config(None, {"run.algorithm": name}).evaluation.starts == expected
    flags = ["--algo", name, "--set", "evaluation.starts=shared"]
    assert config_from_flags(*flags).evaluation.starts == "shared"


def test_every_algorithms_default_is_a_setting_it_can_play():
    for name in ALGORITHMS:
        cls = ALGORITHMS[name]
        assert cls.starts in playable_starts(cls), name


def test_shared_starts_are_the_seeds_every_run_played_before_the_key():
    _, batch, asked, seeds = inputs({**ARS, "evaluation.starts": "shared"})
    assert seeds == seeding.training_episode_seeds(0, 3, 5)
    assert len(batch) == asked + 1  # the centre plays them too


def test_own_starts_differ_for_every_candidate_and_the_centre():
    _, batch, asked, seeds = inputs({**ARS, "evaluation.starts": "own"})
    assert seeds.shape == (asked + 1, 5) and len(batch) == asked + 1
    assert len({s for row in seeds.tolist() for s in row}) == seeds.size  # no seed twice
    shared = set(seeding.training_episode_seeds(0, 3, 5))
    held_out = set(seeding.heldout_episode_seeds(0, 3, 100))
    assert not (shared | held_out) & set(seeds.ravel().tolist())


def test_pairs_share_starts_within_a_pair_and_differ_across_pairs():
    _, _, asked, seeds = inputs({**ARS, "evaluation.starts": "pairs"})
    rows = [tuple(row) for row in seeds.tolist()]
    assert all(rows[2 * i] == rows[2 * i + 1] for i in range(asked // 2))
    assert len(set(rows)) == asked // 2 + 1  # one per pair, and the centre's own


def test_seeds_depend_on_the_generation_and_the_run_seed():
    _, _, _, own = inputs({**ARS, "evaluation.starts": "own"})
    _, _, _, later = inputs({**ARS, "evaluation.starts": "own"}, generation=4)
    _, _, _, other = inputs({**ARS, "evaluation.starts": "own", "run.seed": 1})
    assert not set(own.ravel()) & set(later.ravel()) and not set(own.ravel()) & set(other.ravel())


@pytest.mark.parametrize("setting", ["own", "pairs"])
def test_one_policy_plays_the_same_episodes_exactly_where_its_rows_share_a_group(setting):
    """Played, not only seeded: one policy in every row returns alike within a group only."""
    overrides = {
        **ARS,
        "env.id": "Pendulum-v1",  # continuous returns: two starts give two returns
        "env.max_episode_steps": 30,
        "evaluation.episodes": 2,
        "evaluation.starts": setting,
    }
    setup, batch, asked, seeds = inputs(overrides)
    same = np.repeat(np.asarray(batch)[:1], len(batch), axis=0)  # the first candidate everywhere
    with Evaluator(setup, "serial", 1, 1) as evaluator:
        returns = evaluator.evaluate(same, seeds).returns
    groups = starts.groups(ALGORITHMS["ars"], setting, asked, centre=True)
    for i in range(len(batch)):
        for j in range(len(batch)):
            assert np.array_equal(returns[i], returns[j]) == (groups[i] == groups[j]), (i, j)


def test_groups_of_an_algorithm_without_pairs():
    assert playable_starts(Algorithm) == ("shared", "own")
    with pytest.raises(ValueError, match="no mirrored pairs"):
        Algorithm.start_groups("pairs", 4)


def test_pairs_without_mirrored_candidates_and_an_unknown_value_are_exit_2_naming_the_key(
    tmp_path,
):
    for flags, needle in (
        (["--algo", "ga", "--set", "evaluation.starts=pairs"], "no mirrored pairs"),
        (["--set", "evaluation.starts=paired"], "must be one of shared, pairs, own"),
    ):
        result = run_cli("run", *flags, *as_flags(TINY), cwd=tmp_path)
        assert result.returncode == 2, result.stderr
        line = result.stderr.strip()
        assert "\n" not in line and "evaluation.starts" in line and needle in line, line
    assert not (tmp_path / "populations").exists()


def test_the_setting_is_saved_and_a_changed_one_on_resume_is_refused(tmp_path):
    cfg = evolve.make_config(None, {**TINY, **ARS, "run.generations": 4, "run.checkpoint_every": 2})
    run = evolve.run(cfg, name="r", directory=tmp_path)
    config_file = run.path / "config.toml"
    assert 'starts = "own"' in config_file.read_text()
    config_file.write_text(config_file.read_text().replace('starts = "own"', 'starts = "shared"'))
    message = usage_error(evolve.resume, run.path, generations=6)
    assert "evaluation.starts = 'shared'" in message and "made with evaluation.starts = 'own'" in (
        message
    )


def test_a_run_saved_before_the_key_reads_and_resumes_as_shared(tmp_path):
    """Its algorithm's default now is own, but the run was made with the shared starts."""
    overrides = {**TINY, **ARS, "run.generations": 4, "run.checkpoint_every": 2}
    straight = evolve.run(
        evolve.make_config(None, {**overrides, "evaluation.starts": "shared"}),
        name="straight",
        directory=tmp_path,
    )
    half = evolve.run(
        evolve.make_config(
            None, {**overrides, "evaluation.starts": "shared", "run.generations": 2}
        ),
        name="old",
        directory=tmp_path,
    )
    config_file = half.path / "config.toml"
    config_file.write_text(config_file.read_text().replace('starts = "shared"\n', ""))
    assert "starts" not in config_file.read_text()
    assert evolve.load_run(half.path).config.evaluation.starts == "shared"
    evolve.resume(half.path, generations=4)
    assert history(half.path) == history(straight.path)
