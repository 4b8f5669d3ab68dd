"""Policy files: `evolve export` writes one, `evolve.load_policy` acts as the champion, bit for bit.

One tiny run of each policy kind (MLP heads, linear, normalised, NEAT), exported in-process; the
CLI through subprocesses; the file in a process where gymnasium and matplotlib cannot be
imported; and bad files, each refused by one line naming it.
"""

import ast
import io
import json
import pickle
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import one_line_error, run_cli, without_modules

import evolve
from evolve.runtime import policyfile

TINY = {"run.generations": 3, "evaluation.episodes": 1, "env.max_episode_steps": 40}
KINDS = {
    "binary": ("CartPole-v1", "ga", {"ga.pop_size": 6}),
    "categorical": ("Acrobot-v1", "ga", {"ga.pop_size": 6}),
    "tanh-box": ("Pendulum-v1", "ga", {"ga.pop_size": 6}),
    "clip-box": ("Pendulum-v1", "ga", {"ga.pop_size": 6, "policy.box_actions": "clip"}),
    "raw-box": ("Pendulum-v1", "ga", {"ga.pop_size": 6, "policy.box_actions": "raw"}),
    "normalised": (
        "CartPole-v1",
        "ga",
        {"ga.pop_size": 10, "policy.normalize_obs": True, "policy.obs_clip": 3.0},
    ),
    "linear-ars": (
        "Pendulum-v1",
        "ars",
        {
            "ars.directions": 2,
            "ars.top_directions": 2,
            "policy.normalize_obs": True,
            "policy.box_actions": "clip",
        },
    ),
    "paper-ars": (  # no biases, the outputs unclipped, float64: the reference code's M x
        "Pendulum-v1",
        "ars",
        {
            "ars.directions": 2,
            "ars.top_directions": 2,
            "policy.normalize_obs": True,
            "policy.box_actions": "raw",
            "policy.bias": False,
            "policy.precision": "float64",
        },
    ),
    "float64-normalised": (
        "fake_envs:Offset-v0",
        "ga",
        {"ga.pop_size": 10, "policy.normalize_obs": True},
    ),
    "neat": ("CartPole-v1", "neat", {"neat.pop_size": 10}),
    "neat-box": ("Pendulum-v1", "neat", {"neat.pop_size": 10}),
}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Each kind's run directory and its exported policy file."""
    root = tmp_path_factory.mktemp("export")
    files = {}
    for kind, (env, algorithm, overrides) in KINDS.items():
        cfg = evolve.make_config(
            None, {**TINY, "env.id": env, "run.algorithm": algorithm, **overrides}
        )
        run = evolve.run(cfg, name=kind, directory=root / "runs")
        files[kind] = (run.path, root / f"{kind}.npz")
        evolve.export(run, files[kind][1])
    return files


def _observations(policy, n=64, seed=0):
    """Random observations around and well beyond the env's usual scale."""
    rng = np.random.default_rng(seed)
    scale = np.exp(rng.uniform(-3, 3, size=(n, 1)))
    return (rng.normal(size=(n, policy.obs_dim)) * scale).astype(
        policy.meta["observation"]["dtype"]
    )


@pytest.mark.parametrize("kind", KINDS)
def test_a_policy_file_acts_as_the_champion_bit_for_bit(exported, kind):
    run_dir, path = exported[kind]
    champion = evolve.load_run(run_dir).champion()
    policy = evolve.load_policy(path)
    obs = _observations(policy)
    batch, expected = policy(obs), champion(obs)
    assert batch.dtype == expected.dtype and batch.tobytes() == expected.tobytes()
    for one in obs[:8]:
        got, want = policy(one), champion(one)
        assert type(got) is type(want) and np.asarray(got).tobytes() == np.asarray(want).tobytes()


def test_the_file_says_what_it_holds(exported):
    meta = evolve.load_policy(exported["normalised"][1]).meta
    assert meta["format"] == "evolve-policy" and meta["format_version"] == 1
    assert meta["env"] == "CartPole-v1" and meta["evolve_version"] == evolve.__version__
    assert meta["network"] == {"kind": "mlp", "sizes": [4, 16, 1], "activation": "tanh"}
    assert meta["head"] == {"kind": "binary", "start": 0, "threshold": 0.0}
    assert meta["filter"] == {"clip": 3.0}
    assert meta["champion"]["run"] == "normalised"
    linear = evolve.load_policy(exported["linear-ars"][1]).meta
    assert linear["network"]["sizes"] == [3, 1] and linear["head"]["kind"] == "clipped_box"
    assert evolve.load_policy(exported["tanh-box"][1]).meta["head"]["kind"] == "squashed_box"
    assert evolve.load_policy(exported["neat"][1]).meta["network"]["kind"] == "neat"
    wide = evolve.load_policy(exported["float64-normalised"][1]).meta
    assert wide["observation"] == {"dim": 2, "dtype": "float64"}
    with np.load(exported["normalised"][1], allow_pickle=False) as archive:
        assert archive["obs_std"].dtype == np.float64 and not np.all(archive["obs_std"] == 1)


@pytest.mark.parametrize("kind", ["normalised", "float64-normalised", "neat-box"])
def test_evaluating_the_file_gives_the_runs_numbers(exported, kind):
    run_dir, path = exported[kind]
    of_run = evolve.evaluate(run_dir, episodes=3, seed=4, episode_returns=True)
    for policy in (evolve.load_policy(path), str(path)):
        of_file = evolve.evaluate(policy=policy, episodes=3, seed=4, episode_returns=True)
        assert of_file["policy"] == f"policy file {path}"
        assert {**of_file, "policy": None} == {**of_run, "policy": None}
    assert len(of_run["returns"]) == 3 and np.mean(of_run["returns"]) == of_run["mean"]


def test_evaluate_plays_any_function_of_observations():
    def left_when_leaning_left(obs):
        return (obs[:, 2] >= 0).astype(np.int64)

    by_function = evolve.evaluate(
        policy=left_when_leaning_left, env="CartPole-v1", episodes=4, episode_returns=True
    )
    by_baseline = evolve.evaluate(policy="basic", episodes=4, episode_returns=True)
    assert "returns" not in evolve.evaluate(policy="basic", episodes=1)
    assert by_function["policy"] == "policy left_when_leaning_left"
    assert by_function["returns"] == by_baseline["returns"]
    with pytest.raises(evolve.ArgumentError, match="must name the env"):
        evolve.evaluate(policy=left_when_leaning_left)
    with pytest.raises(evolve.UsageError, match="one action per observation"):
        evolve.evaluate(policy=lambda obs: 0, env="CartPole-v1", episodes=2)


@pytest.mark.parametrize("kind", ["neat", "normalised"])
def test_the_file_runs_where_gymnasium_and_matplotlib_cannot_be_imported(exported, tmp_path, kind):
    run_dir, path = exported[kind]
    obs = _observations(evolve.load_policy(path), n=16)
    np.save(tmp_path / "obs.npy", obs)
    script = (
        "import sys, numpy as np, evolve\n"
        f"policy = evolve.load_policy({str(path)!r})\n"
        f"actions = policy(np.load({str(tmp_path / 'obs.npy')!r}))\n"
        "print(actions.tolist())\n"
        "heavy = [m for m in ('gymnasium', 'matplotlib', 'neat') if m in sys.modules]\n"
        "print(heavy)\n"
        "print(sorted(m for m in sys.modules if m.startswith('evolve.')\n"
        "             and not m.startswith('evolve.runtime')))\n"
    )
    env = without_modules(tmp_path / "shims", "gymnasium", "matplotlib", "neat")
    done = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert json.loads(lines[0]) == evolve.load_run(run_dir).champion()(obs).tolist()
    assert lines[1] == "[]"
    # Of evolve beyond its runtime: the version and the registry's names, which every import of
    # evolve declares (evolve/__init__.py); none of the machinery that runs or evaluates.
    assert ast.literal_eval(lines[2]) == [
        "evolve.config",
        "evolve.config.plugins",
        "evolve.core",
        "evolve.core.registry",
        "evolve.version",
    ]


def _rewritten(path, out, change):
    """A copy of a policy file with `change(arrays)` applied (meta as a dict under `meta`)."""
    with np.load(path, allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["meta"] = json.loads(arrays["meta"].tobytes())
    change(arrays)
    if "meta" in arrays:
        arrays["meta"] = policyfile.encode_meta(arrays["meta"])
    np.savez(out, **arrays)
    return out


def _top(key, value):
    def change(arrays):
        arrays["meta"][key] = value

    return change


def _set(table, key, value):
    def change(arrays):
        arrays["meta"][table][key] = value

    return change


BAD = {
    "truncated": "not a policy file, or a truncated one",
    "a pickle": "not a policy file, or a truncated one (This file contains pickled",
    "an object array": "not a policy file, or a truncated one (Object arrays cannot be loaded",
    "one .npy array": "not a policy file (one .npy array, not an archive)",
    "a huge declared shape": "declares arrays too large to load",
    "empty": "not a policy file, or a truncated one",
    "a weight of another shape": "array weight_0 is float32 shaped (3, 16), expected float32 "
    "or float64 shaped (4, 16)",
    "a weight of another dtype": "array bias_1 is float64 shaped (1,), expected float32",
    "a NaN weight": "array weight_1 holds nan: must be finite",
    "format version 2": "policy file format version 2; this evolve reads version 1",
    "no meta": "not a policy file (no meta array of JSON bytes)",
    "an unknown activation": "network.activation = 'gelu': unknown",
    "a head of another size": "a categorical head of 3 outputs on a network of 1",
    "an extra array": "an array planted that no policy file of this kind has",
    "a negative std": "array obs_std holds a value <= 0 or NaN",
}


def _bad_file(kind, good, out):
    """A broken copy of the normalised CartPole policy file."""
    if kind == "truncated":
        out.write_bytes(good.read_bytes()[:-100])
        return out
    if kind == "empty":
        out.write_bytes(b"")
        return out
    if kind == "a pickle":
        out.write_bytes(pickle.dumps({"meta": "planted"}))
        return out
    if kind == "a huge declared shape":
        header = io.BytesIO()
        np.save(header, np.zeros(2, np.uint8))
        with zipfile.ZipFile(out, "w") as archive:
            archive.writestr("meta.npy", header.getvalue().replace(b"(2,)", b"(99999999999999,)"))
        return out
    if kind == "one .npy array":
        np.save(out.with_suffix(".npy"), np.zeros(3))
        return out.with_suffix(".npy").rename(out)
    changes = {
        "a weight of another shape": lambda a: a.update(weight_0=a["weight_0"][:3]),
        "a weight of another dtype": lambda a: a.update(bias_1=a["bias_1"].astype(np.float64)),
        "a NaN weight": lambda a: a.update(weight_1=np.full_like(a["weight_1"], np.nan)),
        "format version 2": lambda a: a["meta"].update(format_version=2),
        "no meta": lambda a: a.pop("meta"),
        "an unknown activation": _set("network", "activation", "gelu"),
        "a head of another size": lambda a: a["meta"].update(
            head={"kind": "categorical", "start": 0, "n": 3}
        ),
        "an extra array": lambda a: a.update(planted=np.zeros(2)),
        "an object array": lambda a: a.update(planted=np.array([None], dtype=object)),
        "a negative std": lambda a: a.update(obs_std=-a["obs_std"]),
    }
    return _rewritten(good, out, changes[kind])


@pytest.mark.parametrize("kind", BAD)
def test_a_bad_policy_file_is_one_error_naming_it(exported, tmp_path, kind):
    path = _bad_file(kind, exported["normalised"][1], tmp_path / "bad.npz")
    with pytest.raises(evolve.PolicyFileError) as caught:
        evolve.load_policy(path)
    assert str(caught.value).startswith(f"{path}: {BAD[kind]}")


def test_a_tampered_neat_network_is_refused(exported, tmp_path):
    def reads_ahead(arrays):
        arrays["link_src"] = arrays["link_src"] + 1000

    path = _rewritten(exported["neat"][1], tmp_path / "bad.npz", reads_ahead)
    with pytest.raises(evolve.PolicyFileError, match="a link reads a column that does not exist"):
        evolve.load_policy(path)


def test_the_cli_exports_and_refuses_bad_files_in_one_line(tmp_path):
    done = run_cli(
        "run",
        "--set",
        "ga.pop_size=4",
        "--generations",
        "1",
        "--episodes",
        "1",
        "--name",
        "cp",
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    done = run_cli("export", "cp", "--out", "out/cp.npz", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("wrote out/cp.npz: mlp champion of cp (generation 0")
    played = run_cli(
        "evaluate", "--policy", "out/cp.npz", "--episodes", "2", "--json", cwd=tmp_path
    )
    of_run = run_cli("evaluate", "cp", "--episodes", "2", "--json", cwd=tmp_path)
    assert {**json.loads(played.stdout), "policy": None} == {
        **json.loads(of_run.stdout),
        "policy": None,
    }
    assert run_cli("export", "cp", cwd=tmp_path).stdout.startswith("wrote cp.npz")

    (tmp_path / "broken.npz").write_bytes(b"PK\x03\x04 not really")
    for args, expected in [
        (["evaluate", "--policy", "broken.npz"], "evolve: error: broken.npz: not a policy file"),
        (["evaluate", "--policy", "missing.npz"], "evolve: error: missing.npz: no such policy"),
        (["export", "nope"], "evolve: error: "),
        (["export", "cp", "--out", "cp.pkl"], "evolve: error: --out cp.pkl: a policy file ends in"),
    ]:
        assert one_line_error(run_cli(*args, cwd=tmp_path)).startswith(expected)


def test_the_archive_holds_no_pickle_and_no_compressed_member(exported):
    with zipfile.ZipFile(io.BytesIO(exported["neat"][1].read_bytes())) as archive:
        assert {info.compress_type for info in archive.infolist()} == {zipfile.ZIP_STORED}
    with np.load(exported["neat"][1], allow_pickle=False) as archive:
        assert all(archive[name].dtype.kind in "biuf" for name in archive.files)


def test_the_deploying_pages_example_runs(exported, tmp_path, monkeypatch, capsys):
    page = (Path(__file__).parent.parent / "docs" / "deploying.md").read_text()
    example = re.search(r"```python\n(.*?)```", page, re.DOTALL)
    assert example is not None
    shutil.copy(exported["binary"][1], tmp_path / "cartpole.npz")
    monkeypatch.chdir(tmp_path)
    exec(compile(example.group(1), "docs/deploying.md", "exec"), {})
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith("CartPole-v1 {'activation': 'tanh'")
    assert printed[1].startswith("return ")


FLOAT32_MLPS = [k for k in KINDS if not k.startswith("neat") and k != "paper-ars"]


@pytest.mark.parametrize("kind", FLOAT32_MLPS)
def test_an_mlp_exports_to_onnx_with_the_same_actions(exported, tmp_path, kind):
    onnx = pytest.importorskip("onnx")
    from onnx.reference import ReferenceEvaluator

    run_dir, path = exported[kind]
    meta = evolve.export(run_dir, tmp_path / "policy.onnx")
    model = onnx.load(tmp_path / "policy.onnx")
    assert json.loads(model.metadata_props[0].value) == meta
    policy = evolve.load_policy(path)
    obs = _observations(policy)
    (actions,) = ReferenceEvaluator(model).run(None, {"obs": obs})
    expected = policy(obs)
    assert actions.dtype == expected.dtype and actions.shape == expected.shape
    if expected.dtype == np.int64:
        assert np.array_equal(actions, expected)
    else:
        assert np.allclose(actions, expected, rtol=1e-5, atol=1e-5)


def test_a_neat_network_exports_to_npz_only(exported, tmp_path):
    pytest.importorskip("onnx")
    with pytest.raises(evolve.UsageError, match="a neat network exports to .npz only"):
        evolve.export(exported["neat"][0], tmp_path / "policy.onnx")


def test_a_float64_mlp_exports_to_npz_only_with_float64_weights(exported, tmp_path):
    run_dir, path = exported["paper-ars"]
    with np.load(path, allow_pickle=False) as arrays:
        assert arrays["weight_0"].dtype == np.float64 and not arrays["bias_0"].any()
    pytest.importorskip("onnx")
    with pytest.raises(evolve.UsageError, match="a float64 MLP exports to .npz only"):
        evolve.export(run_dir, tmp_path / "policy.onnx")


def test_a_policy_files_env_module_is_imported_only_when_named(exported, tmp_path):
    planted = _rewritten(
        exported["binary"][1], tmp_path / "planted.npz", _top("env", "payload:CartPole-v1")
    )
    (tmp_path / "payload.py").write_text("raise SystemExit('payload ran')\n")
    with pytest.raises(evolve.UsageError, match="needs module 'payload', which evolve imports"):
        evolve.evaluate(policy=str(planted), episodes=1)
    assert "payload" not in sys.modules
