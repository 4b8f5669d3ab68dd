"""A run's champion as a policy file: one `.npz` that acts with numpy alone.

What the file holds is described in `evolve.runtime.policyfile`, which reads it. The network and
head come from the run's representation (`Representation.describe`), the observation filter is
the one the champion was evaluated with, and the file is written atomically.
"""

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from evolve.core import store
from evolve.core.results import saved_champion, saved_config
from evolve.envs import checks
from evolve.errors import ArgumentError, UsageError
from evolve.runtime import policyfile
from evolve.version import __version__

SUFFIXES = (".npz", ".onnx")


def policy_arrays(run_dir: Path) -> dict[str, np.ndarray]:
    """The arrays of the policy file of a run's champion, its metadata as `meta`."""
    cfg, info = saved_config(run_dir)
    best = saved_champion(run_dir, cfg, info)
    if not hasattr(best.representation, "describe"):
        raise UsageError(
            f"run {run_dir.name}: its algorithm's candidates ({type(best.representation).__name__})"
            " cannot be written as a policy file (their representation has no describe)"
        )
    described, network_arrays = best.representation.describe(best.batch)
    arrays = dict(network_arrays)
    obs_filter: dict[str, Any] | None = None
    if best.obs_filter is not None:
        obs_filter = {"clip": best.obs_filter.clip}
        arrays["obs_mean"], arrays["obs_std"] = best.obs_filter.mean, best.obs_filter.std
    observation_dtype = checks.observation_dtype(info.observation_space)
    meta = {
        "format": policyfile.FORMAT,
        "format_version": policyfile.FORMAT_VERSION,
        "evolve_version": __version__,
        "env": info.id,
        "env_kwargs": dict(cfg.env.kwargs),
        "max_episode_steps": cfg.env.max_episode_steps,
        "observation": {"dim": info.obs_dim, "dtype": observation_dtype.name},
        "filter": obs_filter,
        **described,
        "champion": {
            "run": run_dir.name,
            **{
                key: best.meta.get(key)
                for key in ("algorithm", "generation", "fitness", "eval_return")
            },
        },
    }
    arrays[policyfile.META] = policyfile.encode_meta(meta)
    return arrays


def write(run_dir: Path, out: Path) -> dict[str, Any]:
    """Write the policy file of a run's champion to `out`; its metadata.

    A `.npz` is the policy file itself; an `.onnx` the same policy as an ONNX model (MLPs only,
    `evolve.core.onnx_graph`).
    """
    suffix = out.suffix.lower()
    if suffix not in SUFFIXES:
        raise ArgumentError("out", out, f"a policy file ends in {' or '.join(SUFFIXES)}")
    arrays = policy_arrays(run_dir)
    if suffix == ".onnx":
        from evolve.core import onnx_graph

        store.write_out(out, onnx_graph.model_bytes(arrays, f"run {run_dir.name}"))
        meta: dict[str, Any] = json.loads(arrays[policyfile.META].tobytes())
        return meta
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]
    store.write_out(out, buffer.getvalue())
    return policyfile.load_policy(out).meta
