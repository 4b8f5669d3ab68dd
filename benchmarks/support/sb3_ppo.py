"""Stable-Baselines3's PPO on one env and seed, evaluated as evolve evaluates: the reference curve.

Run by a Python that has SB3 (a scratch venv, see docs/comparing.md), never by evolve's: this
file imports only numpy, gymnasium, torch and SB3. `benchmarks/ppo_vs_sb3.py` runs it by
subprocess with the hyperparameters of evolve's preset; by hand it runs rl-baselines3-zoo's
(`hyperparams/ppo.yml`: its LunarLander-v2 entry for v3) and, for MuJoCo v5, CleanRL's, with
`--hyperparameters` JSON on top of them:

    /tmp/sb3venv/bin/python benchmarks/support/sb3_ppo.py LunarLander-v3 --seed 0 --steps 1000000 \
        --threshold 200 --threads 1

The training envs are the zoo's: `n_envs` copies in a DummyVecEnv (env i seeded seed + i), in
a VecNormalize (observations and rewards, the zoo's gamma) where the zoo's `normalize` is set.
At the end of a rollout once another `--eval-every` training env steps have passed (as evolve
checks after each generation), of one whose ended training episodes reached the threshold on
average (as evolve evaluates a champion whose training fitness reaches it), and of the last,
the policy that played the rollout (before its update: evolve's champion) plays fresh episodes
that never serve training, greedily (`deterministic=True`) and on observations normalised by
the training statistics, frozen: first `--screen-episodes`, and only if their mean reaches the
threshold the rest of `--eval-episodes` (0 screen episodes: all of them every time, evolve's
way). The run stops at the first evaluation whose `--eval-episodes` mean reaches the threshold,
or after `--steps`. Each evaluation prints a JSON line `{"env_steps", "seconds",
"cpu_seconds", "heldout", "episodes"}`: the wall-clock and this process's CPU seconds of
training, evaluations excluded (with one torch thread, the CPU seconds are close to the
wall-clock on an idle core, whatever else the machine runs); the last line adds `"final":
true` and `"solved"`.
"""

import argparse
import json
import math
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

#: CleanRL's ppo_continuous_action.py rollout (its MuJoCo runs): one env of 2,048 steps in a
#: VecNormalize of observations and rewards; the rest of its settings are SB3's defaults.
_CLEANRL_MUJOCO = {"normalize": True, "n_envs": 1, "n_steps": 2048}

#: The rollouts and hyperparameters by env: rl-baselines3-zoo's hyperparams/ppo.yml, CleanRL's
#: for MuJoCo (SB3's defaults elsewhere).
ZOO: dict[str, dict[str, Any]] = {
    "CartPole-v1": {
        "n_envs": 8,
        "n_steps": 32,
        "batch_size": 256,
        "gae_lambda": 0.8,
        "gamma": 0.98,
        "n_epochs": 20,
        "ent_coef": 0.0,
        "learning_rate": "lin_0.001",
        "clip_range": "lin_0.2",
    },
    "LunarLander-v3": {
        "n_envs": 16,
        "n_steps": 1024,
        "batch_size": 64,
        "gae_lambda": 0.98,
        "gamma": 0.999,
        "n_epochs": 4,
        "ent_coef": 0.01,
    },
    "HalfCheetah-v5": _CLEANRL_MUJOCO,
    "Hopper-v5": _CLEANRL_MUJOCO,
    "Walker2d-v5": _CLEANRL_MUJOCO,
}

ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}
EVAL_BATCH = 10  # held-out episodes played side by side, one batched forward pass per step


def schedule(value: Any) -> Any:
    """A number, or the zoo's `"lin_X"`: X falling linearly to 0 over the run."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda remaining: remaining * start
    return value


def build(env_id: str, seed: int, hyper: dict[str, Any]) -> tuple[PPO, Any]:
    """The zoo's training envs and SB3's PPO over them; the VecNormalize (None without)."""
    hyper = dict(hyper)
    n_envs = int(hyper.pop("n_envs", 1))
    normalize = hyper.pop("normalize", False)
    env = make_vec_env(env_id, n_envs=n_envs, seed=seed)
    norm = None
    if normalize:
        options = normalize if isinstance(normalize, dict) else {}
        norm = env = VecNormalize(env, gamma=hyper.get("gamma", 0.99), **options)
    policy_kwargs = dict(hyper.pop("policy_kwargs", {}))
    if "activation_fn" in policy_kwargs:
        policy_kwargs["activation_fn"] = ACTIVATIONS[policy_kwargs["activation_fn"]]
    for key in ("learning_rate", "clip_range"):
        if key in hyper:
            hyper[key] = schedule(hyper[key])
    model = PPO(
        "MlpPolicy",
        env,
        seed=seed,
        device="cpu",
        policy_kwargs=policy_kwargs,
        verbose=0,
        **hyper,
    )
    return model, norm


def heldout_seeds(seed: int, evaluation: int, episodes: int) -> list[int]:
    """Reset seeds for an evaluation's episodes: a stream of their own, new at each evaluation."""
    state = np.random.SeedSequence([seed, 1, evaluation]).generate_state(episodes)
    return [int(s) for s in state]


def play(model: PPO, norm: Any, envs: list[gym.Env], seeds: list[int]) -> list[float]:
    """The greedy returns of the policy on one episode per seed, `len(envs)` at a time."""
    returns: list[float] = []
    for start in range(0, len(seeds), len(envs)):
        batch = seeds[start : start + len(envs)]
        obs = [env.reset(seed=s)[0] for env, s in zip(envs, batch, strict=False)]
        totals = [0.0] * len(batch)
        live = list(range(len(batch)))
        while live:
            seen = np.stack([obs[i] for i in live])
            if norm is not None:
                seen = norm.normalize_obs(seen)
            actions, _ = model.predict(seen, deterministic=True)
            still = []
            for i, action in zip(live, actions, strict=True):
                obs[i], reward, terminated, truncated, _ = envs[i].step(action)
                totals[i] += float(reward)
                if not (terminated or truncated):
                    still.append(i)
            live = still
        returns += totals
    return returns


class HeldOut(BaseCallback):
    """Evaluates the policy that played a rollout, at its end; stops training at the first pass.

    That policy, before the rollout's update, is the one evolve evaluates: the champion, the
    policy that played the generation. A rollout is evaluated once another `eval_every` env
    steps have passed, when its ended training episodes reached the threshold on average
    (evolve's trigger: the champion's training fitness), and at the end of the budget.
    """

    def __init__(self, args: argparse.Namespace, norm: Any) -> None:
        super().__init__()
        self.args, self.norm = args, norm
        self.envs = [gym.make(args.env_id) for _ in range(min(EVAL_BATCH, args.eval_episodes))]
        self.evaluations = 0
        self.evaluated_at = 0
        self.eval_seconds = self.eval_cpu = 0.0
        self.started = self.started_cpu = 0.0
        self.solved = False
        self.finished: list[float] = []  # training returns of the episodes the rollout ended
        self.last: dict[str, Any] = {}

    def _on_training_start(self) -> None:
        self.started, self.started_cpu = time.perf_counter(), time.process_time()

    def _on_rollout_end(self) -> None:
        every = self.args.eval_every
        periodic = self.num_timesteps // every > self.evaluated_at // every
        reached = bool(self.finished) and np.mean(self.finished) >= self.args.threshold
        self.finished = []
        if self.num_timesteps >= self.args.steps:
            self.evaluate(screen=0)
        elif periodic or reached:
            self.evaluate(screen=self.args.screen_episodes)

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            if "episode" in info:  # Monitor's record of an episode that ended: its env return
                self.finished.append(float(info["episode"]["r"]))
        return not self.solved

    def evaluate(self, screen: int) -> None:
        """Play the held-out episodes (the screen first) and print the line."""
        seconds = time.perf_counter() - self.started - self.eval_seconds
        cpu = time.process_time() - self.started_cpu - self.eval_cpu
        clock, clock_cpu = time.perf_counter(), time.process_time()
        args = self.args
        seeds = heldout_seeds(args.seed, self.evaluations, args.eval_episodes)
        first = screen if 0 < screen < args.eval_episodes else args.eval_episodes
        returns = play(self.model, self.norm, self.envs, seeds[:first])
        if first < len(seeds) and np.mean(returns) >= args.threshold:
            returns += play(self.model, self.norm, self.envs, seeds[first:])
        heldout = float(np.mean(returns))
        self.solved = len(returns) == args.eval_episodes and heldout >= args.threshold
        self.evaluations += 1
        self.evaluated_at = self.num_timesteps
        self.eval_seconds += time.perf_counter() - clock
        self.eval_cpu += time.process_time() - clock_cpu
        self.last = {
            "env_steps": self.num_timesteps,
            "seconds": round(seconds, 3),
            "cpu_seconds": round(cpu, 3),
            "heldout": heldout,
            "episodes": len(returns),
        }
        print(json.dumps(self.last), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("env_id")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=1_000_000, help="training env steps at most")
    parser.add_argument(
        "--hyperparameters", default="{}", help="JSON, on top of the zoo's for the env"
    )
    parser.add_argument("--threshold", type=float, default=math.inf, help="held-out mean to stop")
    parser.add_argument("--eval-every", type=int, default=20_000, help="training env steps")
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--screen-episodes", type=int, default=10, help="0: no screen")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args()
    try:
        given = json.loads(args.hyperparameters)
    except json.JSONDecodeError as error:
        parser.error(f"--hyperparameters: not JSON ({error})")
    if not isinstance(given, dict):
        parser.error("--hyperparameters: expected a JSON object")
    torch.set_num_threads(args.threads)
    hyper = ZOO.get(args.env_id, {}) | given
    model, norm = build(args.env_id, args.seed, hyper)
    held = HeldOut(args, norm)
    model.learn(total_timesteps=args.steps, callback=held)
    print(json.dumps({**held.last, "final": True, "solved": held.solved}), flush=True)


if __name__ == "__main__":
    main()
