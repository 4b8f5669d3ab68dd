"""evolve's PPO beside Stable-Baselines3's: the same envs, seeds, hyperparameters and held-out episodes.

For each env (`--envs`, presets) and seed (`--seeds` of them from `--first-seed`, 0), evolve runs
`ppo` on the preset (its `[ppo]` settings, with `run.algorithm = "ppo"`) through `evolve.run` on
`--workers` processes and, with `--sb3-python PATH` (a Python that has SB3: never evolve's
dependency, see docs/comparing.md), `support/sb3_ppo.py` runs SB3's PPO in that interpreter with
the same hyperparameters, read from the same config (`sb3_hyperparameters`), on one process of
`--sb3-threads` torch threads. Both
evaluate the policy that played a generation (SB3: a rollout), after it, once another
`--eval-every` training env steps have passed (the env's interval below), when its training
episodes reached the threshold on average, and at the end of the budget: `--eval-episodes`
fresh episodes, greedily, on observations normalised by the training statistics. SB3 first
plays `--screen-episodes` of them and the rest only if those reach the threshold, which saves
its evaluations time (its curve's points below the threshold are means of the screen). A run
stops at the first evaluation whose mean reaches the threshold, or after the env's budget:

- `cartpole` (CartPole-v1): threshold 475 (the env's), 100k env steps, every 5k;
- `lunarlander` (LunarLander-v3): threshold 200 (the env's), 1M env steps, every 20k;
- `halfcheetah`, `hopper`, `walker2d` (v5): no threshold, 1M env steps, every 100k, the last
  evaluation's return set beside CleanRL's PPO at 1M steps (MuJoCo v4, mean of its 3 seeds).

Each run prints a line as it ends: env steps and training seconds to the threshold (held-out
evaluations excluded on both sides; for SB3 also its process's CPU seconds, which a loaded
machine inflates less), the last held-out return, and its curve (env steps in thousands:
held-out return). The table at the end gives the medians over seeds with the worst
seed's beside each (a run that missed the threshold counts as the slowest).

    python benchmarks/ppo_vs_sb3.py --sb3-python /tmp/sb3venv/bin/python          # all, 5 seeds
    python benchmarks/ppo_vs_sb3.py --envs lunarlander --sb3-python /tmp/sb3venv/bin/python
    python benchmarks/ppo_vs_sb3.py --envs halfcheetah --seeds 3 --arms sb3 --sb3-python ...
    python benchmarks/ppo_vs_sb3.py --smoke              # tiny, evolve only (CI has no SB3)
"""

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from support.measure import load, machine, table

import evolve
from evolve.config import Config
from evolve.config.sources import parse_assignment
from evolve.errors import UsageError

SB3_SCRIPT = Path(__file__).parent / "support" / "sb3_ppo.py"


@dataclass(frozen=True)
class Task:
    """What a run of an env is measured by: a threshold to reach, or the return after a budget."""

    threshold: float | None  # None: run the whole budget
    steps: int
    eval_every: int  # training env steps between held-out evaluations
    goal: str  # issue 24's, set beside the result


TASKS = {
    "cartpole": Task(475.0, 100_000, 5_000, "within 100k env steps"),
    "lunarlander": Task(200.0, 1_000_000, 20_000, "within 1M env steps, under 240 s"),
    "halfcheetah": Task(None, 1_000_000, 100_000, "CleanRL's 2,906 at 1M steps"),
    "hopper": Task(None, 1_000_000, 100_000, "CleanRL's 2,052 at 1M steps"),
    "walker2d": Task(None, 1_000_000, 100_000, "CleanRL's 2,891 at 1M steps"),
}


@dataclass(frozen=True)
class Result:
    """One run: reached the threshold or not, env steps and training seconds, its curve."""

    solved: bool
    env_steps: int
    seconds: float
    curve: list[tuple[int, float]]  # (training env steps, held-out return) of each evaluation
    cpu_seconds: float = math.nan  # SB3's process's CPU seconds of training (NaN: not measured)

    @property
    def final(self) -> float:
        """The last held-out return (NaN: never evaluated)."""
        return self.curve[-1][1] if self.curve else math.nan


def evolve_config(preset: str, seed: int, args: argparse.Namespace) -> Config:
    """The preset with `ppo`, the task's budget and threshold and the shared held-out protocol."""
    task = TASKS[preset]
    overrides: dict[str, Any] = {
        "run.algorithm": "ppo",
        "run.seed": seed,
        "run.max_env_steps": args.steps or task.steps,
        "run.generations": 1_000_000,
        "run.target": math.inf if task.threshold is None else task.threshold,
        "run.eval_every": 0,
        "run.eval_every_steps": args.eval_every or task.eval_every,
        "run.eval_episodes": args.eval_episodes,
        "run.eval_block": math.gcd(args.eval_episodes, 10),
        "evaluation.workers": args.workers,
        **args.overrides,
    }
    return evolve.make_config(preset, overrides)


def evolve_run(preset: str, seed: int, args: argparse.Namespace) -> Result:
    """evolve's `ppo` on the preset, summed up as the SB3 side sums up its own."""
    cfg = evolve_config(preset, seed, args)
    with tempfile.TemporaryDirectory() as directory:
        run = evolve.run(cfg, name=f"{preset}-ppo-s{seed}", directory=args.keep or directory)
    outcome = run.outcome
    if outcome is None:
        raise RuntimeError("evolve.run returned no outcome")
    steps, held = run.history["env_steps"], run.history["eval_return"]
    curve = [(int(s), float(r)) for s, r in zip(steps, held, strict=True) if r == r]
    return Result(
        solved=outcome.solved,
        env_steps=outcome.env_steps,
        seconds=outcome.seconds - outcome.eval_seconds,
        curve=curve,
    )


def sb3_hyperparameters(cfg: Config) -> dict[str, Any]:
    """The config's PPO settings in SB3's names (`support/sb3_ppo.py`'s `--hyperparameters`).

    SB3's rollout (`n_steps` steps of each of `n_envs` envs) stays rl-baselines3-zoo's, which
    the script has: evolve's generation of `evaluation.episodes` whole episodes approximates it
    (each preset says how), and has no `n_steps`. A Box policy's actions are SB3's Gaussian
    clipped to the bounds, evolve's `policy.box_actions = "clip"` (SB3 squashes with a tanh only
    with gSDE).
    """
    ppo, policy = cfg.algorithm, cfg.policy
    normalize = policy.normalize_obs or ppo.normalize_reward
    return {
        "batch_size": ppo.minibatch_size,
        "n_epochs": ppo.epochs,
        "gamma": ppo.discount,
        "gae_lambda": ppo.gae_lambda,
        "clip_range": ppo.clip_range,
        "clip_range_vf": ppo.clip_range_vf or None,
        "learning_rate": f"lin_{ppo.learning_rate!r}" if ppo.lr_decay else ppo.learning_rate,
        "ent_coef": ppo.ent_coef,
        "vf_coef": ppo.vf_coef,
        "max_grad_norm": ppo.max_grad_norm,
        "normalize_advantage": ppo.normalize_advantage,
        "normalize": normalize
        and {
            "norm_obs": policy.normalize_obs,
            "norm_reward": ppo.normalize_reward,
            "clip_obs": policy.obs_clip or math.inf,
            "clip_reward": ppo.reward_clip,
        },
        "policy_kwargs": {
            "net_arch": {"pi": list(policy.hidden), "vf": list(ppo.value_hidden)},
            "activation_fn": policy.activation,
            "log_std_init": ppo.log_std_init,
            "ortho_init": True,  # evolve's PPO initialises orthogonally, as SB3 does by default
        },
    }


def sb3_run(preset: str, seed: int, args: argparse.Namespace) -> Result:
    """SB3's PPO in `--sb3-python` with the preset's hyperparameters and the same protocol."""
    cfg = evolve_config(preset, seed, args)
    task = TASKS[preset]
    command = [
        args.sb3_python,
        str(SB3_SCRIPT),
        cfg.env.id,
        f"--seed={seed}",
        f"--steps={cfg.run.max_env_steps}",
        f"--hyperparameters={json.dumps(sb3_hyperparameters(cfg))}",
        f"--threshold={math.inf if task.threshold is None else task.threshold}",
        f"--eval-every={cfg.run.eval_every_steps}",
        f"--eval-episodes={args.eval_episodes}",
        f"--screen-episodes={args.screen_episodes}",
        f"--threads={args.sb3_threads}",
    ]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        sys.exit(f"{SB3_SCRIPT.name} failed on {cfg.env.id} seed {seed}: {last}")
    lines = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    curve = [(line["env_steps"], line["heldout"]) for line in lines if not line.get("final")]
    last_line = lines[-1]
    return Result(
        solved=last_line["solved"],
        env_steps=last_line["env_steps"],
        seconds=last_line["seconds"],
        cpu_seconds=last_line["cpu_seconds"],
        curve=curve,
    )


def check_sb3(python: str) -> None:
    """Exit 2 with one line unless `python` runs and imports stable_baselines3."""
    try:
        done = subprocess.run(
            [python, "-c", "import stable_baselines3"], capture_output=True, text=True
        )
    except OSError as error:
        print(f"--sb3-python {python}: cannot run it ({error.strerror})", file=sys.stderr)
        sys.exit(2)
    if done.returncode != 0:
        why = (done.stderr.strip().splitlines() or ["no output"])[-1]
        print(f"--sb3-python {python}: cannot import stable_baselines3 ({why})", file=sys.stderr)
        sys.exit(2)


def median_worst(runs: list[Result], value: str, fmt: str, whole_budget: bool) -> str:
    """The median of a run value over the seeds and the worst seed's ("-": not measured).

    To the threshold (a run that missed it the slowest), or of the whole budget for a task
    without one.
    """
    if any(math.isnan(getattr(r, value)) for r in runs):
        return "-"
    values = [getattr(r, value) if r.solved or whole_budget else math.inf for r in runs]
    middle, worst = statistics.median(values), max(values)
    if not math.isfinite(middle):
        return "not reached"
    return f"{middle:{fmt}} (worst {f'{worst:{fmt}}' if math.isfinite(worst) else 'not reached'})"


def final_worst(runs: list[Result]) -> str:
    """The median of the last held-out returns, and the lowest seed's."""
    finals = [r.final for r in runs]
    return f"{statistics.median(finals):,.0f} (worst {min(finals):,.0f})"


def curve_text(curve: list[tuple[int, float]]) -> str:
    """`steps in thousands: return` for each evaluation."""
    return " ".join(f"{steps / 1000:g}k:{value:.0f}" for steps, value in curve)


def parse_arguments() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", default=",".join(TASKS), help="presets, comma-separated")
    parser.add_argument("--seeds", type=int, default=5, help="how many seeds")
    parser.add_argument("--first-seed", type=int, default=0, help="the first of them")
    parser.add_argument(
        "--arms", help="evolve, sb3 or evolve,sb3 (default: both with --sb3-python, else evolve)"
    )
    parser.add_argument("--sb3-python", metavar="PATH", help="a Python with stable_baselines3")
    parser.add_argument("--sb3-threads", type=int, default=1, help="torch threads of SB3")
    parser.add_argument("--workers", type=int, default=2, help="evolve's processes")
    parser.add_argument("--steps", type=int, default=0, help="env-step budget (0: the env's)")
    parser.add_argument(
        "--eval-every", type=int, default=0, help="training env steps (0: the env's)"
    )
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--screen-episodes", type=int, default=10, help="SB3's; 0: none")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--keep", metavar="DIR", help="keep evolve's runs in DIR (evolve plot)")
    parser.add_argument("--smoke", action="store_true", help="tiny budget (CI; SB3 if given)")
    args = parser.parse_args()
    if args.smoke:
        args.envs, args.seeds, args.steps = "cartpole", 1, 512
        args.eval_every, args.eval_episodes, args.screen_episodes = 256, 2, 0
    unknown = [e for e in args.envs.split(",") if e not in TASKS]
    if unknown:
        parser.error(f"--envs: unknown env {unknown[0]!r} (known: {', '.join(TASKS)})")
    args.arms = (args.arms or ("evolve,sb3" if args.sb3_python else "evolve")).split(",")
    if any(arm not in ("evolve", "sb3") for arm in args.arms):
        parser.error(f"--arms: expected evolve, sb3 or evolve,sb3, not {','.join(args.arms)!r}")
    if "sb3" in args.arms and args.sb3_python is None:
        parser.error("--arms sb3 needs --sb3-python PATH")
    if args.sb3_python is not None:
        check_sb3(args.sb3_python)
    args.overrides = {}
    try:
        for text in args.set:
            section, key, value = parse_assignment(text)
            args.overrides[f"{section}.{key}"] = value
        for preset in args.envs.split(","):  # every config checked before the first run
            evolve_config(preset, 0, args)
    except UsageError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
    return args


def main() -> None:
    args = parse_arguments()
    print(machine())
    print(load(), flush=True)
    runners = {"evolve": evolve_run, "sb3": sb3_run}
    header = ["run", "reached", "env steps", "training s", "CPU s", "last held-out"]
    rows, summary = [], []
    for preset in args.envs.split(","):
        results: dict[str, list[Result]] = {arm: [] for arm in args.arms}
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            for arm in args.arms:
                r = runners[arm](preset, seed, args)
                results[arm].append(r)
                rows.append(
                    [
                        f"{preset} seed {seed}, {arm}",
                        "yes" if r.solved else "no",
                        f"{r.env_steps:,}",
                        f"{r.seconds:.1f}",
                        "-" if math.isnan(r.cpu_seconds) else f"{r.cpu_seconds:.1f}",
                        f"{r.final:.1f}",
                    ]
                )
                cells = zip(header, rows[-1], strict=True)
                print("  ".join(f"{k}: {v}" for k, v in cells), f"({load()})", flush=True)
                print(f"  curve: {curve_text(r.curve)}", flush=True)
        whole_budget = TASKS[preset].threshold is None
        for arm, runs in results.items():
            summary.append(
                [
                    f"{preset}, {arm}",
                    "-" if whole_budget else f"{sum(r.solved for r in runs)}/{len(runs)}",
                    median_worst(runs, "env_steps", ",.0f", whole_budget),
                    median_worst(runs, "seconds", ".1f", whole_budget),
                    median_worst(runs, "cpu_seconds", ".1f", whole_budget),
                    final_worst(runs),
                    TASKS[preset].goal,
                ]
            )
    print()
    print(table(header, rows))
    print()
    columns = ["env, arm", "reached", "env steps", "training s", "CPU s", "last held-out"]
    print(table([*columns, "goal"], summary))
    print(load())


if __name__ == "__main__":
    main()
