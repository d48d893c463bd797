"""The env docstring's example runs as written (doctest), and the README's commands exist."""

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


def test_readme_specialist_rows_are_their_records():
    """Issue 7 §1.11: the README's specialist table says what each agent's ``record.json`` says
    (lap, QSS lap, ratio, overspeed steps and largest overspeed; it once said 0.02 m/s where the
    record says 0.140)."""
    import json
    import re

    readme = (ROOT / "README.md").read_text()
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
