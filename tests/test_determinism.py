"""Same config and seed => same history (all but `seconds`), whatever the backend and worker count."""

import pytest
from helpers import history

import evolve
from evolve.config import load_source


def run(tmp_path, name, *assignments):
    sources = load_source(None)
    for text in assignments:
        sources.apply(text)
    run_dir = evolve.run(
        evolve.api.config_from_sources(sources), name=name, directory=tmp_path
    ).path
    return history(run_dir), (run_dir / "champion.evolve").read_bytes()


CASES = {
    "CartPole-v1": [
        "env.id=CartPole-v1",
        "ga.pop_size=30",
        "run.generations=4",
        "run.eval_every=2",
        "run.eval_episodes=5",
        "run.target=inf",
    ],
    "Acrobot-v1": [
        "env.id=Acrobot-v1",
        "ga.pop_size=8",
        "run.generations=2",
        "evaluation.episodes=2",
        "env.max_episode_steps=120",
        "run.eval_episodes=2",
        "run.target=inf",
    ],
    "Pendulum-blocks": [  # held-out episodes in blocks shared by the workers
        "env.id=Pendulum-v1",
        "ga.pop_size=6",
        "run.generations=2",
        "evaluation.episodes=2",
        "run.eval_every=1",
        "run.eval_episodes=6",
        "run.eval_block=2",
        "run.target=inf",
    ],
    "Pendulum-stochastic": [
        "env.id=Pendulum-v1",
        "ga.pop_size=8",
        "run.generations=2",
        "evaluation.episodes=2",
        "policy.stochastic=true",
        "run.eval_episodes=2",
        "ga.crossover=0.5",
    ],
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_history_is_identical_for_serial_and_1_2_3_workers(tmp_path, case):
    reference = run(tmp_path, "serial", *CASES[case], "evaluation.backend=serial")
    assert len(reference[0]) > 2
    for workers in (1, 2, 3):
        other = run(
            tmp_path,
            f"w{workers}",
            *CASES[case],
            "evaluation.backend=process",
            f"evaluation.workers={workers}",
            "evaluation.chunks_per_worker=3",
        )
        assert other == reference, f"{workers} workers differ from serial"


@pytest.mark.parametrize(
    "case, extra",
    [
        ("CartPole-v1", []),
        # outputs handed to the env unclipped: evolve's dynamics clamp the torque as gymnasium does
        ("Pendulum-stochastic", ["policy.box_actions=raw", "ga.sigma=3.0"]),
    ],
)
def test_vector_env_and_sub_env_loop_give_the_same_run(tmp_path, case, extra):
    args = CASES[case] + extra + ["evaluation.backend=serial"]
    assert run(tmp_path, "vec", *args) == run(
        tmp_path, "loop", *args, "evaluation.vector_env=false"
    )


def test_the_seed_matters(tmp_path):
    args = CASES["CartPole-v1"] + ["evaluation.backend=serial"]
    assert run(tmp_path, "s0", *args)[0] != run(tmp_path, "s1", *args, "run.seed=1")[0]
