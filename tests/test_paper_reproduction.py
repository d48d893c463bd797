"""Paper reproduction (docs/paper-reproduction.md): the embedded Fig. 9 table, the re-implemented
MATLAB algorithm of the paper, and the project's converged laps for the paper's car."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from fs_lap_env import solve_qss

_PATH = Path(__file__).resolve().parents[1] / "scripts" / "paper_reproduction.py"
_spec = importlib.util.spec_from_file_location("paper_reproduction", _PATH)
pr = importlib.util.module_from_spec(_spec)
sys.modules["paper_reproduction"] = pr
_spec.loader.exec_module(pr)

#: Rows of Fig. 9 whose printed time no reading of the printed MATLAB reproduces (measured
#: algorithm - table: C7 -0.0048, C14 +0.0311, C18 +0.0230, C19 -0.0756 s).
UNREPRODUCED = {"C7", "C14", "C18", "C19"}


def test_embedded_table_sums_to_paper_total():
    assert len(pr.PAPER_TABLE) == 26
    assert abs(sum(r[-1] for r in pr.PAPER_TABLE) - 65.5386) < 1e-3
    assert abs(sum(r[2] for r in pr.PAPER_TABLE) - 1000.0) < 1e-3
    pr.check_track_matches_table()  # same names, radii and lengths as tracks/fb2020_endurance


def test_reimplemented_algorithm_reproduces_the_table():
    segs = pr.reimplement(pr.PAPER)
    # 22 of 26 rows to the table's 4 printed decimals (1e-4 s: rounding, C21 is 5.4e-5 off).
    for s, row in zip(segs, pr.PAPER_TABLE):
        if s.name not in UNREPRODUCED:
            assert abs(s.time_s - row[-1]) < 1e-4, s.name
        else:
            assert abs(s.time_s - row[-1]) > 1e-3, s.name
    # Lap: measured 65.5123 s, 0.0263 s under the table, all of it from the four rows above.
    lap = sum(s.time_s for s in segs)
    assert abs(lap - pr.PAPER_TOTAL_S) < 0.03


def test_exact_reimplementation_equals_project_solver():
    # Every quirk switched off, the re-implementation is the exact continuum QSS of the same model:
    # it must equal the project's solve_qss (0.05 m grid; measured differences 2e-5 and 6e-5 s).
    for opts, preset in ((pr.EXACT_302, "ojaswat2020_as_coded"), (pr.EXACT_320, "ojaswat2020")):
        assert abs(pr.lap(opts) - solve_qss("fb2020_endurance", preset).lap_time_s) < 1e-3


def test_converged_project_laps_in_documented_bracket():
    # docs/paper-reproduction.md: 68.114 s (320) and 67.063 s (302), bracket +-0.005 s.
    assert 68.109 <= solve_qss("fb2020_endurance", "ojaswat2020").lap_time_s <= 68.119
    assert 67.058 <= solve_qss("fb2020_endurance", "ojaswat2020_as_coded").lap_time_s <= 67.068


def test_gap_budget_closes_and_json_runs(capsys):
    res = pr.compute(with_project=False)
    w = res["waterfall"]
    assert w[0]["lap_s"] == pytest.approx(65.5386)
    assert sum(x["delta_s"] for x in w[1:]) == pytest.approx(pr.lap(pr.EXACT_320) - 65.5386, abs=1e-9)
    by = {x["step"]: x["delta_s"] for x in w[1:]}
    assert by["curves_brake_time"] > 0.5 and by["corner_mass_302"] > 0.9  # the two largest causes
    assert not pr.violations(pr.reimplement(pr.EXACT_320), 320.0)  # exact lap: no cap broken
    assert pr.main(["--json", "--no-project"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["paper_table_total_s"] == pytest.approx(65.5386, abs=1e-3)
