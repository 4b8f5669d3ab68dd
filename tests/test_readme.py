"""The README's Python API example runs as it is."""

import re
from pathlib import Path

README = Path(__file__).parent.parent / "README.md"


def test_the_python_api_example_runs(tmp_path, monkeypatch):
    section = README.read_text().split("## Python API", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code is not None
    monkeypatch.chdir(tmp_path)
    exec(compile(code.group(1), "README.md", "exec"), {})
    runs = list((tmp_path / "populations").iterdir())
    assert len(runs) == 1 and (runs[0] / "champion.evolve").exists()
    exec(compile(code.group(1), "README.md", "exec"), {})  # again: a new run, not a clash
    assert len(list((tmp_path / "populations").iterdir())) == 2


def test_the_readme_test_command_is_the_one_ci_runs():
    setup = README.read_text().split("## Set up and run", 1)[1].split("```sh\n", 1)[1]
    commands = [line.split("  #")[0].strip() for line in setup.split("```")[0].splitlines()]
    assert commands[0].startswith("git clone ")
    assert commands[1] == "pip install . && evolve run"
    ci = (README.parent / ".ci" / "run").read_text().splitlines()
    assert commands[2] == "pip install '.[test]' && python -m pytest -q" and commands[2] in ci
