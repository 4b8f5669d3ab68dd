"""A saved champion in a plain gymnasium loop: no evolve session, just observations in, actions out.

    python examples/deploy_champion.py                       # trains one first, in populations/
    python examples/deploy_champion.py populations/NAME      # or plays a run you already have

`evolve.load_run(DIR).champion()` is a greedy policy of raw observations (a run's observation
filter, if it normalised them, applied inside), for one observation or a batch.
"""

import sys
from pathlib import Path

import gymnasium as gym

import evolve


def play(run_dir: str | Path, episodes: int = 5, seed: int = 0) -> list[float]:
    """Play the champion of `run_dir` on `episodes` episodes of its env; their returns."""
    run = evolve.load_run(run_dir)
    policy = run.champion()
    limit = run.config.env.max_episode_steps  # 0: the env's own
    env = gym.make(run.config.env.id, max_episode_steps=limit or None, **run.config.env.kwargs)
    returns = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            observation, reward, terminated, truncated, _ = env.step(policy(observation))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    print(f"{run.path.name} on {run.config.env.id}: returns {[round(r) for r in returns]}")
    return returns


def main(directory: str | Path = "populations", overrides: dict | None = None) -> list[float]:
    """Train a CartPole-v1 champion in `directory`, then play it."""
    run = evolve.run(evolve.make_config("cartpole", overrides or {}), directory=directory)
    return play(run.path)


if __name__ == "__main__":
    if len(sys.argv) > 1 and (Path(sys.argv[1]) / "config.toml").is_file():
        play(sys.argv[1])
    else:
        main(*sys.argv[1:2])
