"""Make the evolve 0.2 CMA-ES run with the code of commit 5f64526: `python make.py CHECKOUT`."""

import csv
import json
import math
import shutil
import sys
from pathlib import Path

sys.path.insert(0, sys.argv[1])  # the checkout's evolve, not the installed one
import evolve  # noqa: E402
from evolve.core import machine  # noqa: E402

assert evolve.__file__.startswith(sys.argv[1]), evolve.__file__
HERE = Path(__file__).parent
RUN = {
    "run.algorithm": "cma-es",
    "run.generations": 4,
    "run.target": math.inf,
    "run.checkpoint_every": 2,
    "run.eval_every": 2,
    "run.eval_episodes": 3,
    "evaluation.episodes": 2,
    "evaluation.workers": 1,
    "cma-es.pop_size": 6,
    "policy.hidden": [4],
}
straight = evolve.run(evolve.make_config(None, RUN), name="straight", directory=HERE).path
half = {**RUN, "run.generations": 2}
made = evolve.run(evolve.make_config(None, half), name="cma-es-cartpole", directory=HERE).path
for name in ("run.log", "run.lock"):
    (made / name).unlink()
with open(straight / "history.csv", newline="") as f:
    rows = list(csv.reader(f))
seconds = rows[0].index("seconds")
record = machine.record()
expected = {
    "cma-es-cartpole": {"resumed_history": [r[:seconds] + r[seconds + 1 :] for r in rows]},
    "verified_on": [{k: record[k] for k in machine.keys_for("gymnasium.envs.classic_control")}],
}
(HERE / "expected.json").write_text(json.dumps(expected, indent=1) + "\n")
shutil.rmtree(straight)
