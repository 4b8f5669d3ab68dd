"""Observation normalisation, reward shift and overflowing returns."""

import fake_envs  # noqa: F401  (registers the test envs)
import numpy as np
import pytest
from helpers import outcome, setup_for, told_run

import evolve
from evolve.core import checkpoint, selected, starts, store
from evolve.envs.lockstep import open_lockstep
from evolve.evaluation import Evaluator, PlayOptions
from evolve.evaluation.rollout import play
from evolve.policies.normalization import Moments, ObsFilter, ObsStats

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


def moments_of(*batches):
    """The moments of batches of observations, one group each."""
    return Moments(
        np.array([len(b) for b in batches]),
        np.array([b.mean(axis=0) for b in batches]),
        np.array([((b - b.mean(axis=0)) ** 2).sum(axis=0) for b in batches]),
    )


def test_running_statistics_equal_those_of_all_observations_at_once():
    rng = np.random.default_rng(0)
    batches = [rng.normal(5.0, 3.0, size=(n, 3)) for n in (7, 1, 30, 12)]
    stats = ObsStats.empty(3)
    stats.add(moments_of(*batches[:2]))  # as if each batch were one individual's observations
    stats.add(moments_of(*batches[2:]))
    every = np.concatenate(batches)
    np.testing.assert_allclose(stats.mean, every.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(stats.variance, every.var(axis=0, ddof=1), rtol=1e-10)
    filtered = stats.filter(clip=1.0)(every.astype(np.float32))
    assert filtered.dtype == np.float32 and np.abs(filtered).max() <= 1.0


def test_a_constant_coordinate_is_filtered_to_zero_not_blown_up():
    stats = ObsStats.empty(2)
    stats.add(moments_of(np.array([[1.0, 1.0], [1.0, 2.0], [1.0, 3.0]])))
    assert stats.filter(0.0)(np.array([[1.0, 2.0]], dtype=np.float32))[0, 0] == 0.0
    assert ObsStats.empty(2).filter(0.0)(np.array([[4.0, -2.0]], dtype=np.float32)).tolist() == [
        [4.0, -2.0]
    ]  # nothing seen yet: the identity


def test_an_individuals_moments_do_not_depend_on_its_chunk():
    setup = setup_for("Pendulum-v1", hidden=(4,), max_episode_steps=30)
    params = np.random.default_rng(1).normal(size=(6, setup.representation.n_params))
    options = PlayOptions(obs_stats=True)
    with Evaluator(setup, "serial", 1, 1) as evaluator:
        whole = evaluator.evaluate(params, [11, 12, 13], options).obs_moments
    lockstep = open_lockstep(setup.info, 30, True)
    parts = [
        play(
            setup.representation.actor(params[a:b].astype(np.float32)),
            lockstep,
            [11, 12, 13],
            obs_stats=True,
        ).obs_moments
        for a, b in ((0, 1), (1, 4), (4, 6))
    ]
    assert whole is not None and all(p is not None for p in parts)
    for name in ("count", "mean", "m2"):
        together = np.concatenate([getattr(p, name) for p in parts])
        assert np.array_equal(getattr(whole, name), together)
    assert whole.count.tolist() == [90] * 6  # 3 episodes of 30 steps, every observation seen


SHIFTED = {  # Counter's [t / 20, a] with offset + t / 20 in a float64 space (fake_envs.Offset)
    "policy.normalize_obs": True,
    "ga.pop_size": 6,
    "run.generations": 3,
    "run.target": float("inf"),
    "evaluation.episodes": 2,
    "evaluation.backend": "serial",
}


def test_a_normalising_run_on_finite_observations_of_1e200_fails_no_individual(tmp_path, caplog):
    overrides = {**SHIFTED, "env.id": "fake_envs:HugeObs-v0"}
    run = evolve.run(evolve.make_config(None, overrides), name="huge", directory=tmp_path)
    assert not run.history["failed"].any() and (run.history["best"] == 20).all()
    assert "NaN/inf" not in caplog.text  # float32 held 1e200 as inf


def test_a_coordinate_of_1e8_plus_minus_1_keeps_its_std_and_is_not_filtered_out(tmp_path):
    overrides = {**SHIFTED, "env.id": "fake_envs:Offset-v0"}
    run = evolve.run(evolve.make_config(None, overrides), name="offset", directory=tmp_path)
    arrays, _ = store.load(checkpoint.path_for(run.path, 3), "checkpoint")
    saved = {k.removeprefix("obs_stats."): v for k, v in arrays.items() if "obs_stats." in k}
    stats = ObsStats.from_arrays(saved, 2)
    # every episode's first coordinate, whatever the actions: 3 generations x 6 x 2 episodes
    seen = np.tile(np.arange(20) / 20, 3 * 6 * 2)
    assert stats.count == seen.size and stats.mean[0] == pytest.approx(1e8 + seen.mean())
    obs_filter = stats.filter(0.0)
    assert obs_filter.std[0] == pytest.approx(seen.std(ddof=1), rel=1e-6)  # not 0, not inf
    z = obs_filter(np.array([[1e8 + 1.0, 0.0]]))[0, 0]  # not filtered to 0 as a constant is
    assert z == pytest.approx((1.0 - seen.mean()) / seen.std(ddof=1), rel=1e-5)


def test_a_float32_filter_saved_by_older_versions_filters_as_it_did_then():
    rng = np.random.default_rng(5)
    mean, std = (rng.normal(size=3).astype(np.float32) for _ in range(2))
    std = np.abs(std) + np.float32(0.5)
    old = ObsFilter.from_arrays({"obs_mean": mean, "obs_std": std, "obs_clip": np.array(2.0)}, 3)
    obs = rng.normal(0.0, 3.0, size=(200, 3))
    then = np.clip((obs.astype(np.float32) - mean) / std, -2.0, 2.0)  # float32 arithmetic
    assert then.dtype == np.float32 and np.array_equal(old(obs), then)
    now = ObsFilter(mean.astype(np.float64), std.astype(np.float64), 2.0)
    assert not np.array_equal(now(obs), then)  # a float64 filter would play another policy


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


def test_float64_statistics_are_the_same_bits_on_any_workers_and_chunks(tmp_path):
    saved = []
    for name, evaluation in (
        ("serial", {}),
        ("pooled", {"evaluation.backend": "process", "evaluation.workers": 2}),
    ):
        overrides = {**SHIFTED, "env.id": "fake_envs:Offset-v0", "evaluation.chunks_per_worker": 3}
        run = evolve.run(
            evolve.make_config(None, overrides | evaluation), name=name, directory=tmp_path
        )
        arrays, _ = store.load(checkpoint.path_for(run.path, 3), "checkpoint")
        saved.append({k: v for k, v in arrays.items() if k.startswith("obs_stats.")})
    assert saved[0].keys() == saved[1].keys() == {f"obs_stats.{k}" for k in ("count", "mean", "m2")}
    assert all(np.array_equal(saved[0][k], saved[1][k]) for k in saved[0])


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
    setup = selected.setup_for(run.config, run.env)
    lockstep = open_lockstep(setup.info, 500, True)
    cls = selected.algorithm_class(run.config)
    asked = cls.population_size(run.config.algorithm, setup.representation.n_params)
    assert len(seen) > 1  # champions of several generations, the filter of each its own
    for generation, (arrays, fitness) in seen.items():
        actor = setup.representation.actor(setup.representation.from_champion(arrays))
        seeds = starts.training_seeds(run.config, cls, generation, asked, centre=True)
        if isinstance(seeds, np.ndarray):  # each its own start: ARS's champion, its centre, last
            seeds = seeds[-1]
        played = play(actor, lockstep, seeds, obs_filter=ObsFilter.from_arrays(arrays, 4))
        assert float(played.returns[0].mean()) == fitness, generation


def test_the_reward_shift_changes_what_the_algorithm_learns_not_the_history(tmp_path):
    overrides = {
        "recorder.pop_size": 5,
        "env.id": "CartPole-v1",
        "run.generations": 2,
        "run.target": float("inf"),
        "evaluation.reward_shift": 1.0,
        "evaluation.backend": "serial",
    }
    told, run = told_run(overrides, tmp_path)
    learned, evaluation = told[0]
    fitness, lengths = evaluation.fitness, evaluation.lengths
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
