"""The env docstring's example runs as written (doctest); the README is a short manual whose commands
exist, whose links resolve and whose results are those of docs/results.md, where each is measured."""

from __future__ import annotations

import doctest
from pathlib import Path

import fs_lap_env.envs.lap as env_module
from fs_lap_env.cli.main import build_parser

ROOT = Path(__file__).resolve().parents[1]


def test_env_docstring_example():
    result = doctest.testmod(env_module, verbose=False)
    assert result.attempted >= 4 and result.failed == 0


def test_readme_commands_exist():
    readme = (ROOT / "README.md").read_text()
    for script in ("scripts/main.sh", "scripts/test.sh"):
        assert f"bash {script}" in readme and (ROOT / script).exists()
    assert 'bash scripts/test.sh -m "not slow"' in readme  # the documented fast subset
    assert '"slow:' in (ROOT / "pyproject.toml").read_text()  # ... whose marker is registered
    assert "bash scripts/test.sh" in (ROOT / ".ci" / "run").read_text()
    commands = set(build_parser()._subparsers._group_actions[0].choices)
    assert {"qss", "tracks", "vehicles", "train", "evaluate", "compare", "ship"} <= commands
    for line in readme.splitlines():
        if line.startswith("fs-lap "):
            assert line.split()[1] in commands, line


def test_ci_reruns_the_property_tests_with_fresh_examples():
    """Issue 7 §1.6: CI runs the property tests once more with fresh random examples (Hypothesis's
    ``fresh`` profile, not the derandomised one), in a bounded step of its own."""
    ci = (ROOT / ".ci" / "run").read_text()
    step = [line for line in ci.splitlines() if "HYPOTHESIS_PROFILE=fresh" in line]
    assert len(step) == 1, ci
    assert "-m property" in step[0] and "timeout " in step[0]
    conftest = (ROOT / "tests" / "conftest.py").read_text()
    assert '"fresh"' in conftest and "derandomize=False" in conftest.replace(" ", "")


def test_results_specialist_rows_are_their_records():
    """docs/results.md's specialist table says what each agent's ``record.json`` says (lap, QSS lap,
    ratio, overspeed steps and largest overspeed)."""
    import json
    import re

    readme = (ROOT / "docs" / "results.md").read_text()
    row = re.compile(r"^\| `agents/(\w+)` \|.*?\| ([\d.]+) s \(QSS ([\d.]+)\) \| \*\*([\d.]+)\*\* \| "
                     r"(\d+) steps, max ([\d.]+) m/s")
    rows = {m.group(1): m.groups()[1:] for m in map(row.match, readme.splitlines()) if m}
    assert {"fb2020_ojaswat2020", "fb2020_consistent"} <= set(rows)
    for agent, (lap, qss, ratio, steps, max_over) in rows.items():
        ev = json.loads((ROOT / "agents" / agent / "record.json").read_text())["evaluation"]
        assert lap == f"{ev['lap_time_s']:.3f}" and qss == f"{ev['qss_lap_time_s']:.3f}", agent
        assert ratio == f"{ev['ratio_to_qss']:.4f}", agent
        assert int(steps) == ev["overspeed_steps"], agent
        assert max_over == f"{ev['max_overspeed_m_s']:.3f}", agent


def test_docs_name_the_training_settings_evaluation_keeps():
    """Issue 7 §1.11: docs/environment.md says evaluation keeps two training settings, ``action_gain``
    and ``overspeed_weight`` (it once named only the first), and the shipped specialists' evaluation
    settings differ from the standard env in nothing else but their track, car and observation."""
    import json

    from fs_lap_env.sim.engine import LapConfig

    docs = (ROOT / "docs" / "environment.md").read_text()
    assert "two training settings that are kept:\n`action_gain`" in docs and "and `overspeed_weight`" in docs
    observation = {"preview_m", "observe_lap_fraction", "privileged_qss", "observe_vehicle",
                   "braking_lookahead", "throttle_lookahead", "exact_braking_need"}
    allowed = {"track", "vehicle", "action_gain", "overspeed_weight"} | observation
    kept = set()
    for agent in ("fb2020_ojaswat2020", "fb2020_consistent"):
        kwargs = json.loads((ROOT / "agents" / agent / "record.json").read_text())["eval_env_kwargs"]
        differ = {k for k, v in kwargs.items() if v != LapConfig.model_fields[k].default}
        assert differ <= allowed, (agent, differ - allowed)
        kept |= differ
    assert {"action_gain", "overspeed_weight"} <= kept


def test_readme_is_a_short_manual():
    """The README stays a manual (at most 300 lines); results and their history live elsewhere."""
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 300, len(lines)


def _relative_links(text: str) -> list[tuple[str, str]]:
    """(path, anchor) of each Markdown link and image that is not a URL; path "" is the page itself."""
    import re

    targets = re.findall(r"\]\(([^)\s]+)\)", text)
    return [tuple(t.partition("#")[::2]) for t in targets if not re.match(r"[a-z][a-z0-9+.-]*:", t)]


def _heading_anchors(text: str) -> set[str]:
    """GitHub's anchors of a page's headings: lower case, punctuation dropped, spaces to hyphens."""
    import re

    headings = re.findall(r"^#+ (.+)$", text, flags=re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in headings}


def test_every_relative_link_in_the_manual_points_to_a_file():
    """Every relative link and image in README.md and docs/*.md names a file in the repository, and
    every #anchor one of that page's headings."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    checked = 0
    for page in pages:
        for path, anchor in _relative_links(page.read_text()):
            target = page.parent / path if path else page
            assert target.exists(), f"{page.relative_to(ROOT)}: broken link {path}"
            if anchor:
                anchors = _heading_anchors(target.read_text())
                assert anchor in anchors, f"{page.relative_to(ROOT)}: no #{anchor} in {path}"
            checked += 1
    assert checked >= 10


def test_the_manual_cites_no_file_outside_the_repository():
    """The docs are self-contained: no path into the workspace's shared folder, and the SPEC they
    cite is docs/model.md."""
    import re

    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = page.read_text()
        assert not re.search(r"(?<![\w/])shared/", text), page.name
        assert not re.search(r"\bSPEC\b", text), page.name


def test_model_md_has_every_section_the_code_cites():
    """Every "SPEC §N" or "docs/model.md §N" cited in src/, tests/ or scripts/ (code and preset files)
    is a numbered section of docs/model.md (so the citations can point there)."""
    import re

    model = (ROOT / "docs" / "model.md").read_text()
    sections = set(re.findall(r"^#+ (\d+(?:\.\d+)*)\. ", model, flags=re.M))
    assert {str(n) for n in range(1, 9)} <= sections
    cited = set()
    for folder in ("src", "tests", "scripts"):
        for path in (p for p in (ROOT / folder).rglob("*") if p.suffix in {".py", ".yaml", ".yml"}):
            for ref in re.findall(r"(?:SPEC|docs/model\.md) §(\d+(?:\.\d+)*)((?:/§\d+)*)", path.read_text()):
                cited.add(ref[0])
                cited.update(re.findall(r"\d+", ref[1]))
    assert cited and cited <= sections, cited - sections


def test_readme_results_are_those_of_results_md():
    """Every figure in the README's results table is one docs/results.md gives (where each is
    measured, with its command), so the two cannot drift apart."""
    import re

    readme = (ROOT / "README.md").read_text()
    results = (ROOT / "docs" / "results.md").read_text()
    section = readme.split("## Results", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and "---" not in line][1:]
    assert len(rows) >= 8
    for row in rows:
        figure = row.split(" | ")[1]
        for number in re.findall(r"\d[\d ]*\.\d+", figure):
            assert number in results, (number, row)
        command = row.rstrip(" |").split(" | ")[-1].strip("`")
        script = re.search(r"scripts/\w+\.py", command)
        assert script is None or (ROOT / script.group()).exists(), row
