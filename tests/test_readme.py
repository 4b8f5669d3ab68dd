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
