"""The README and docs/: short front door, links that lead somewhere."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
PAGES = [ROOT / "README.md", ROOT / "examples" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_the_readme_is_a_front_door_of_at_most_200_lines():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 200


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_relative_link_leads_to_a_file_and_heading(page):
    text = page.read_text()
    for target in LINK.findall(text):
        if re.match(r"[a-z]+://", target):
            continue
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        assert file.exists(), f"{page.name}: link to {target}"
        if anchor and file.suffix == ".md":
            headings = re.findall(r"(?m)^#+ (.*)$", file.read_text())
            slugs = {re.sub(r"[^\w\- ]", "", h).strip().lower().replace(" ", "-") for h in headings}
            assert anchor in slugs, f"{page.name}: no heading for #{anchor} in {file.name}"


def test_the_usage_page_shows_every_flag_of_every_command():
    from evolve.cli.parser import parser

    block = (ROOT / "docs" / "usage.md").read_text().split("```")[1]
    synopses: dict[str, str] = {}
    command = ""
    for line in block.strip().splitlines():
        if line.startswith("evolve "):
            command = line.split()[1]
        synopses[command] = synopses.get(command, "") + line
    commands = next(a for a in parser()._actions if a.dest == "command").choices
    for name, command in commands.items():
        flags = {f for a in command._actions for f in a.option_strings if f.startswith("--")}
        shown = set(re.findall(r"--[a-z-]+", synopses[name]))
        assert flags - {"--help"} == shown, f"docs/usage.md, evolve {name}"


def test_the_api_page_example_runs_twice(tmp_path, monkeypatch):
    code = re.search(r"```python\n(.*?)```", (ROOT / "docs" / "api.md").read_text(), re.S)
    assert code is not None
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        exec(compile(code.group(1), "docs/api.md", "exec"), {})
    assert len(list((tmp_path / "populations").iterdir())) == 2


def test_the_configuration_reference_is_the_one_the_code_generates():
    from evolve import reference

    page = ROOT / "docs" / "configuration-reference.md"
    assert page.read_text() == reference.page(), f"stale {page.name}: run {reference.COMMAND}"


def test_nothing_cites_a_design_file_the_repository_does_not_ship():
    files = [*PAGES, *ROOT.glob("evolve/**/*.py"), *ROOT.glob("benchmarks/**/*.py")]
    assert not [f.name for f in files if "DESIGN" in f.read_text()]


def test_every_docs_page_is_in_the_site_navigation():
    nav = set(re.findall(r":\s*(\S+\.md)\s*$", (ROOT / "mkdocs.yml").read_text(), re.M))
    pages = {page.name for page in (ROOT / "docs").glob("*.md")}
    assert pages == nav, "add each docs/ page to mkdocs.yml's nav (mkdocs build --strict fails)"
