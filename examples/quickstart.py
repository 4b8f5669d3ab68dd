"""Quickstart: evolve a CartPole-v1 policy, evaluate its champion, plot its fitness curve.

    python examples/quickstart.py            # runs in populations/, writes plots/NAME.png

The same as `evolve run && evolve evaluate NAME && evolve plot NAME`, through the Python API.
"""

import sys
from pathlib import Path

import evolve


def main(directory: str | Path = "populations", overrides: dict | None = None) -> evolve.Run:
    """Run the `cartpole` preset (plus `overrides`) in `directory`; print what it reached."""
    cfg = evolve.make_config("cartpole", {"run.seed": 1, **(overrides or {})})
    run = evolve.run(cfg, directory=directory)
    print(f"{run.path}: {run.outcome.reason} after {run.outcome.generations} generations")

    result = evolve.evaluate(run, episodes=100)  # 100 fresh episodes, never used in training
    print(f"held-out mean {result['mean']:.1f} +- {result['std']:.1f}, solved: {result['solved']}")

    out = Path(directory).parent / "plots" / f"{run.path.name}.png"
    out.parent.mkdir(exist_ok=True)
    evolve.plot([run], x="env_steps").savefig(out)
    print(f"wrote {out}")
    return run


if __name__ == "__main__":
    main(*sys.argv[1:2])
