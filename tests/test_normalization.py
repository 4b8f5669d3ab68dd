"""Observation normalisation, reward shift and overflowing returns."""

import fake_envs  # noqa: F401  (registers the test envs)
import numpy as np
import pytest
from helpers import outcome, setup_for

import evolve
from evolve.algorithms import ALGORITHMS
from evolve.core import store
from evolve.core.seeding import training_episode_seeds
from evolve.envs.lockstep import open_lockstep
from evolve.evaluation import Evaluator, PlayOptions, Setup
from evolve.evaluation.rollout import play
from evolve.policies.normalization import ObsFilter, ObsStats

NORMALISED = {
    "env.id": "Pendulum-v1",
    "env.max_episode_steps": 40,
    "ga.pop_size": 9,
    "run.generations": 4,
    "run.checkpoint_every": 2,
    "run.eval_every": 2,
    "run.eval_episodes": 3,
    "run.target": float("inf"),
    "evaluation.episodes": 2,
    "policy.normalize_obs": True,
    "policy.obs_clip": 3.0,
}


def test_running_statistics_equal_those_of_all_observations_at_once():
    rng = np.random.default_rng(0)
    batches = [rng.normal(5.0, 3.0, size=(n, 3)) for n in (7, 1, 30, 12)]
    stats = ObsStats.empty(3)
    for batch in batches:  # as if each batch were one individual's observations
        stats.add(np.array([len(batch)]), batch.sum(axis=0)[None], (batch**2).sum(axis=0)[None])
    every = np.concatenate(batches)
    np.testing.assert_allclose(stats.mean, every.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(stats.variance, every.var(axis=0, ddof=1), rtol=1e-10)
    filtered = stats.filter(clip=1.0)(every.astype(np.float32))
    assert filtered.dtype == np.float32 and np.abs(filtered).max() <= 1.0


def test_a_constant_coordinate_is_filtered_to_zero_not_blown_up():
    stats = ObsStats.empty(2)
    stats.add(np.array([3]), np.array([[3.0, 6.0]]), np.array([[3.0, 14.0]]))
    assert stats.filter(0.0)(np.array([[1.0, 2.0]], dtype=np.float32))[0, 0] == 0.0
    assert ObsStats.empty(2).filter(0.0)(np.array([[4.0, -2.0]], dtype=np.float32)).tolist() == [
        [4.0, -2.0]
    ]  # nothing seen yet: the identity


def test_an_individuals_sums_do_not_depend_on_its_chunk():
    setup = setup_for("Pendulum-v1", hidden=(4,), max_episode_steps=30)
    params = np.random.default_rng(1).normal(size=(6, setup.representation.n_params))
    options = PlayOptions(obs_stats=True)
    with Evaluator(setup, "serial", 1, 1) as evaluator:
        whole = evaluator.evaluate(params, [11, 12, 13], options).obs_sums
    lockstep = open_lockstep(setup.info, 30, True)
    parts = [
        play(
            setup.representation.actor(params[a:b].astype(np.float32)),
            lockstep,
            [11, 12, 13],
            obs_stats=True,
        ).obs_sums
        for a, b in ((0, 1), (1, 4), (4, 6))
    ]
    assert whole is not None and all(p is not None for p in parts)
    for name in ("count", "total", "squares"):
        together = np.concatenate([getattr(p, name) for p in parts])
        assert np.array_equal(getattr(whole, name), together)
    assert whole.count.tolist() == [90] * 6  # 3 episodes of 30 steps, every observation seen


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_a_normalising_run_is_identical_on_any_workers(tmp_path, workers):
    serial = evolve.run(
        evolve.make_config(None, {**NORMALISED, "evaluation.backend": "serial"}),
        name="serial",
        directory=tmp_path,
    )
    pooled = evolve.run(
        evolve.make_config(
            None,
            {**NORMALISED, "evaluation.workers": workers, "evaluation.chunks_per_worker": 3},
        ),
        name="pooled",
        directory=tmp_path,
    )
    assert outcome(pooled.path) == outcome(serial.path)


def test_a_normalising_run_resumes_exactly_and_its_champion_keeps_its_filter(tmp_path):
    seeded = {**NORMALISED, "run.seed": 3}  # its champion is of generation 2: a filter of data
    straight = evolve.run(evolve.make_config(None, seeded), name="straight", directory=tmp_path)
    half = evolve.run(
        evolve.make_config(None, {**seeded, "run.generations": 2}),
        name="half",
        directory=tmp_path,
    )
    evolve.resume(half, generations=4)
    assert outcome(half.path) == outcome(straight.path)
    arrays, meta = store.load_champion(straight.path)
    assert meta["generation"] == 2
    obs_filter = ObsFilter.from_arrays(arrays, 3)
    assert obs_filter is not None and obs_filter.clip == 3.0 and not np.all(obs_filter.mean == 0)
    # evaluate plays the champion through its filter: the same numbers as playing it by hand
    result = evolve.evaluate(straight, episodes=4)
    setup = setup_for("Pendulum-v1", hidden=(16,), max_episode_steps=40)
    actor = setup.representation.actor(arrays["params"][None])
    from evolve.core.seeding import evaluate_episode_seeds

    seeds = evaluate_episode_seeds(0, 4)
    lockstep = open_lockstep(setup.info, 40, True)
    by_hand = play(actor, lockstep, seeds, obs_filter=obs_filter).returns[0]
    unfiltered = play(actor, lockstep, seeds).returns[0]
    assert result["mean"] == float(by_hand.mean()) and result["mean"] != float(unfiltered.mean())
    policy = straight.champion()
    obs = np.array([0.5, -0.5, 1.0], dtype=np.float32)
    assert np.array_equal(policy(obs), actor.act(obs_filter(obs[None, None]), 0)[0][0, 0])


@pytest.mark.parametrize("algorithm", ["ga", "ars"])
def test_a_normalising_champion_replays_its_training_fitness_with_its_saved_filter(
    tmp_path, algorithm
):
    """The champion file holds the filter it was selected with, not its generation's statistics."""
    overrides = {
        **NORMALISED,
        "env.id": "CartPole-v1",
        "env.max_episode_steps": 500,
        "run.algorithm": algorithm,
        "evaluation.backend": "serial",
    }
    overrides.pop("ga.pop_size")
    seen = {}

    def keep_champion(row):
        arrays, meta = store.load_champion(tmp_path / "replayed")
        seen[meta["generation"]] = arrays, meta["fitness"]

    run = evolve.run(
        evolve.make_config(None, overrides),
        name="replayed",
        directory=tmp_path,
        reporters=[keep_champion],
    )
    setup = Setup.from_config(run.config, run.env)
    lockstep = open_lockstep(setup.info, 500, True)
    assert len(seen) > 1  # champions of several generations, the filter of each its own
    for generation, (arrays, fitness) in seen.items():
        actor = setup.representation.actor(setup.representation.from_champion(arrays))
        seeds = training_episode_seeds(0, generation, 2)
        played = play(actor, lockstep, seeds, obs_filter=ObsFilter.from_arrays(arrays, 4))
        assert float(played.returns[0].mean()) == fitness, generation


def test_the_reward_shift_changes_what_the_algorithm_learns_not_the_history(tmp_path):
    told = {}

    class Recorder(ALGORITHMS["random"]):  # type: ignore[misc]
        name = "recorder"

        def tell(self, fitness, evaluation=None):
            told.setdefault(
                len(told), (fitness.copy(), evaluation.fitness.copy(), evaluation.lengths)
            )
            super().tell(fitness, evaluation)

    evolve.register(Recorder)
    try:
        overrides = {
            "run.algorithm": "recorder",
            "recorder.pop_size": 5,
            "env.id": "CartPole-v1",
            "run.generations": 2,
            "run.target": float("inf"),
            "evaluation.reward_shift": 1.0,
            "evaluation.backend": "serial",
        }
        run = evolve.run(evolve.make_config(None, overrides), name="shift", directory=tmp_path)
    finally:
        ALGORITHMS.unregister("recorder")
    learned, fitness, lengths = told[0]
    # CartPole's reward is 1 per step: shifted by 1, every return the algorithm sees is 0
    assert np.array_equal(learned, fitness - lengths.mean(axis=1)) and not learned.any()
    assert run.history["best"][0] == fitness.max() > 0  # the history keeps the env's returns


def test_finite_rewards_whose_sum_overflows_fail_the_individual():
    setup = setup_for("fake_envs:Overflowing-v0", hidden=())
    with Evaluator(setup, "serial", 1, 1) as evaluator:
        result = evaluator.evaluate(np.zeros((2, setup.representation.n_params)), [1, 2])
    assert result.failed.all() and np.isnan(result.fitness).all()
    assert "overflowed" in result.reasons[0]


def test_a_return_that_overflows_fails_its_individual_at_that_step():
    setup = setup_for("fake_envs:Overflowing-v0", hidden=())
    actor = setup.representation.actor(np.zeros((2, setup.representation.n_params)))
    played = play(actor, open_lockstep(setup.info, 50, True), [1, 2])
    assert played.failed.all()  # not only once the evaluator averages the returns
    assert played.reasons[0] == "the return overflowed at step 2 of episode 0"


HUGE = {
    "env.id": "fake_envs:HugeReturns-v0",  # each return 1e308: finite, but not their sum
    "evaluation.episodes": 1,
    "evaluation.backend": "serial",
    "run.generations": 3,
    "run.target": float("inf"),
    "run.eval_every": 1,
    "run.eval_episodes": 3,
}


def test_a_heldout_mean_that_overflows_fails_and_never_solves(tmp_path, caplog):
    overrides = {**HUGE, "ga.pop_size": 4, "run.eval_block": 1}  # every block's mean is finite
    run = evolve.run(evolve.make_config(None, overrides), name="huge", directory=tmp_path)
    assert run.outcome.reason == "generation limit" and run.outcome.generations == 3
    assert np.isnan(run.history["eval_return"]).all()
    assert "held-out evaluation of the champion failed on fake_envs:HugeReturns-v0" in caplog.text
    with pytest.raises(evolve.UsageError, match="returns overflow"):
        evolve.evaluate(run, episodes=3)  # its mean would print as inf (and JSON Infinity)


def test_reinforce_skips_a_step_whose_returns_overflow(tmp_path, caplog):
    overrides = {**HUGE, "run.algorithm": "reinforce", "run.eval_every": 0}
    run = evolve.run(evolve.make_config(None, overrides), name="pg", directory=tmp_path)
    assert not run.history["failed"].any()  # its parameters never became NaN
    assert "the returns overflow" in caplog.text
