"""TensorBoard event files, read back with TensorBoard's own reader (a resume continues them),
and the monitoring page's example of another tracker."""

import re
from pathlib import Path

import numpy as np
import pytest
from helpers import one_line_error, run_cli, without_modules
from tensorboard.backend.event_processing import event_accumulator

import evolve
from evolve.core import tensorboard

OVERRIDES = {"run.seed": 3, "ga.pop_size": 12, "run.target": 1e9, "run.checkpoint_every": 3}


def read_events(directory):
    """Every scalar and histogram event of a run's folder, as TensorBoard loads them."""
    keep_all = {event_accumulator.SCALARS: 0, event_accumulator.HISTOGRAMS: 0}
    accumulator = event_accumulator.EventAccumulator(str(directory), size_guidance=keep_all)
    accumulator.Reload()
    return accumulator


def steps_and_values(accumulator, tag):
    events = accumulator.Scalars(tag)
    return [e.step for e in events], np.array([e.value for e in events])


def test_every_history_column_is_a_scalar_per_generation_and_per_env_step(tmp_path):
    cfg = evolve.make_config("cartpole", {**OVERRIDES, "run.generations": 5, "run.eval_every": 2})
    reporter = evolve.TensorBoard(tmp_path / "tb")
    run = evolve.run(cfg, name="r", directory=tmp_path / "pop", reporters=[reporter])
    events = read_events(tmp_path / "tb" / "r")
    history = run.history
    for column in ("best", "mean", "median", "std", "min", "failed", "seconds", "evaluations"):
        steps, values = steps_and_values(events, f"by_generation/{column}")
        assert steps == [0, 1, 2, 3, 4]
        np.testing.assert_array_equal(values, history[column].astype(np.float32))
        steps, values = steps_and_values(events, f"by_env_steps/{column}")
        assert steps == history["env_steps"].astype(int).tolist()
        np.testing.assert_array_equal(values, history[column].astype(np.float32))
    assert steps_and_values(events, "by_generation/env_steps")[1].tolist() == pytest.approx(
        history["env_steps"].tolist()
    )
    assert steps_and_values(events, "by_env_steps/generation")[1].tolist() == [0, 1, 2, 3, 4]
    measured = ~np.isnan(history["eval_return"])
    steps, values = steps_and_values(events, "by_generation/eval_return")
    assert steps == np.flatnonzero(measured).tolist() == [1, 3]
    np.testing.assert_array_equal(values, history["eval_return"][measured].astype(np.float32))
    rates = steps_and_values(events, "by_generation/steps_per_second")[1]
    assert len(rates) == 5 and (rates > 0).all()
    histograms = events.Histograms("by_generation/fitness")
    assert [h.step for h in histograms] == [0, 1, 2, 3, 4]
    assert all(h.histogram_value.num == 12 for h in histograms)  # one value per candidate
    assert histograms[-1].histogram_value.max == pytest.approx(history["best"][-1])


class CrashAfter(evolve.Reporter):
    """A crash after generation `generation`'s events are written, past its last checkpoint."""

    def __init__(self, generation):
        self.generation = generation

    def end_generation(self, row):
        if row.generation == self.generation:
            raise RuntimeError("crash")


def test_a_resumed_run_continues_the_same_curves_without_overlap(tmp_path):
    cfg = evolve.make_config("cartpole", {**OVERRIDES, "run.generations": 8})
    whole = evolve.run(cfg, name="whole", directory=tmp_path / "pop")
    # checkpoints at generations 0 and 3: the events of 3 and 4 are written again by the resume
    with pytest.raises(RuntimeError, match="crash"):
        evolve.run(
            cfg,
            name="r",
            directory=tmp_path / "pop",
            reporters=[evolve.TensorBoard(tmp_path / "tb"), CrashAfter(4)],
        )
    crashed = read_events(tmp_path / "tb" / "r")
    assert steps_and_values(crashed, "by_generation/best")[0] == [0, 1, 2, 3, 4]
    (event_file,) = (tmp_path / "tb" / "r").glob(tensorboard.EVENT_FILES)
    with event_file.open("ab") as torn:
        torn.write(b"\x40\x00\x00\x00\x00")  # and a record torn by the crash
    resumed = evolve.resume(tmp_path / "pop" / "r", reporters=[evolve.TensorBoard(tmp_path / "tb")])
    events = read_events(tmp_path / "tb" / "r")
    for column in ("best", "mean", "min"):
        steps, values = steps_and_values(events, f"by_generation/{column}")
        assert steps == list(range(8))
        np.testing.assert_array_equal(values, whole.history[column].astype(np.float32))
        steps, values = steps_and_values(events, f"by_env_steps/{column}")
        assert steps == resumed.history["env_steps"].astype(int).tolist()
        assert steps == whole.history["env_steps"].astype(int).tolist()
    assert [h.step for h in events.Histograms("by_generation/fitness")] == list(range(8))


def test_neat_runs_show_their_species(tmp_path):
    cfg = evolve.make_config(
        "cartpole", {"run.algorithm": "neat", "neat.pop_size": 20, "run.generations": 2}
    )
    evolve.run(cfg, name="n", directory=tmp_path / "pop", reporters=[evolve.TensorBoard(tmp_path)])
    steps, species = steps_and_values(read_events(tmp_path / "n"), "by_generation/species")
    assert steps == [0, 1] and (species >= 1).all()


def test_the_cli_writes_event_files_under_the_run_name(tmp_path):
    result = run_cli(
        "run", "--name", "c", "--generations", "2", "--pop-size", "6", "--tensorboard", "tb",
        cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert steps_and_values(read_events(tmp_path / "tb" / "c"), "by_generation/best")[0] == [0, 1]


@pytest.mark.parametrize("command", [["run", "--name", "x"], ["resume", "x"]])
def test_tensorboard_without_its_extra_is_one_line_naming_it(tmp_path, command):
    made = run_cli("run", "--name", "x", "--generations", "1", "--pop-size", "4", cwd=tmp_path)
    assert made.returncode == 0, made.stderr
    env = without_modules(tmp_path / "shims", "tensorboardX")
    name = "y" if command[0] == "run" else "x"
    args = [command[0], *(["--name", name] if command[0] == "run" else ["x"])]
    result = run_cli(*args, "--tensorboard", "tb", cwd=tmp_path, env=env)
    line = one_line_error(result)
    assert line == (
        "evolve: error: TensorBoard event files need tensorboardX: pip install 'evolve-gym[tensorboard]'"
    )
    assert not (tmp_path / "tb").exists() and not (tmp_path / "populations" / "y").exists()


def test_the_tracker_example_of_the_monitoring_page_runs(tmp_path, monkeypatch):
    page = (Path(__file__).parent.parent / "docs" / "monitoring.md").read_text()
    section = page.split("## W&B, MLflow and other trackers", 1)[1]
    code = re.findall(r"```python\n(.*?)```", section, re.S)[1]
    logged = []
    monkeypatch.chdir(tmp_path)
    exec(
        compile(code, "monitoring.md", "exec"),
        {"log_metrics": lambda m, step: logged.append((step, m))},
    )
    assert [step for step, _ in logged] == [0, 1, 2]
    history = evolve.load_run(next((tmp_path / "populations").iterdir())).history
    assert [m["best"] for _, m in logged] == history["best"].tolist()
    assert all(m["fitness_p10"] <= m["median"] for _, m in logged)


def test_a_tensorboard_folder_that_cannot_be_made_is_one_line(tmp_path):
    (tmp_path / "file").write_text("")
    result = run_cli("run", "--name", "z", "--tensorboard", "file/tb", cwd=tmp_path)
    line = one_line_error(result)
    assert line == "evolve: error: --tensorboard file/tb: cannot make it: Not a directory"
    assert not (tmp_path / "populations" / "z").exists()
