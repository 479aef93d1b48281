"""benchmarks/targets_table.py: issue 10's table from a targets.sh run, judged row by row.

The stage row reads the text of ``taisph fragments``; these tests write that text with the package's own
``summary_text``, so a change of its format that the table would misread fails here.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from taisph.analysis.fragments import summary_text

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "targets_table.py"
pytestmark = pytest.mark.skipif(not SCRIPT.exists(), reason="benchmarks/ not beside the tests")


@pytest.fixture(scope="module")
def table():
    spec = importlib.util.spec_from_file_location("targets_table", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _summary(largest: float, water: float) -> dict:
    m_tot, w_tot = 1.0e21, 3.0e20
    return {"snapshot": "snap_00010", "time": 3600.0, "n_particles": 6652, "n_fragments": 40, "n_aggregates": 3,
            "linking_length": 1.0, "h_rule": "mean", "excluded_if": [], "total_mass": m_tot,
            "excluded_mass": 0.0, "largest_remnant_mass": largest * m_tot, "largest_remnant_mass_fraction": largest,
            "second_remnant_mass": 0.3 * m_tot, "second_remnant_mass_fraction": 0.3,
            "escaping_mass": (1 - largest) * m_tot, "escaping_mass_fraction": 1 - largest,
            "total_water_mass": w_tot, "largest_remnant_water_mass": water * w_tot,
            "water_retained_fraction": water, "largest_remnant_water_fraction": water * w_tot / (largest * m_tot)}


@pytest.mark.parametrize(("wall", "largest", "water", "verdict"), [
    (58.5, 0.65061, 0.61395, "| met |"),          # the stage's outcome, in time
    (58.5, 0.6541, 0.6180, "| met |"),            # both within 1 %
    (58.5, 0.65061, 0.6070, "| not met |"),       # water retained 1.1 % lower
    (58.5, 0.6580, 0.61395, "| not met |"),       # largest remnant 1.1 % higher
    (80.5, 0.65061, 0.61395, "| not met |"),      # too slow
])
def test_stage_row(tmp_path, table, wall, largest, water, verdict):
    (tmp_path / "stage_start_end_s.txt").write_text(f"1000.0 {1000.0 + wall}\n")
    (tmp_path / "stage_fragments.txt").write_text(summary_text(_summary(largest, water)) + "\n")
    (row,) = table.stage_row(tmp_path)
    assert row.endswith(verdict)
    assert f"{wall:.1f} s" in row and f"{100 * water:.3f} %" in row


def test_stage_row_unreadable_fragments(tmp_path, table):
    (tmp_path / "stage_start_end_s.txt").write_text("0 50\n")
    (tmp_path / "stage_fragments.txt").write_text("taisph fragments: no snapshot\n")
    (row,) = table.stage_row(tmp_path)
    assert row.endswith("| not met |") and "nan" in row


def test_gravity_rows(tmp_path, table):
    def row(ics, ratio, err, peer_err):
        return {"N": 100000, "ics": ics, "speed_ratio": ratio, "speed_ratio_of_minima": ratio,
                "cpu_ratio": ratio, "taisph_s": 1.0 / ratio, "pytreegrav_s": 1.0,
                "taisph_rms_force_err": err, "pytreegrav_rms_force_err": peer_err}
    rows = [row("plummer", 3.2, 3e-4, 7e-4), row("uniform", 2.2, 7e-4, 3e-3), row("plummer", 3.5, 8e-4, 7e-4)]
    (tmp_path / "gravity_peer.json").write_text(json.dumps({"rows": rows}))
    verdicts = [r.rsplit("|", 2)[1].strip() for r in table.gravity_rows(tmp_path)]
    assert verdicts == ["met", "not met", "not met"]      # the third: faster but less accurate


def test_sphere_and_missing_rows(tmp_path, table):
    for k, (head, base) in enumerate([(5.0e5, 1.5e5), (2.6e5, 1.2e5), (3.0e5, 1.1e5)], start=1):
        for side, rate in (("head", head), ("base", base)):
            (tmp_path / f"sphere_{side}_{k}.json").write_text(
                json.dumps({"basalt_100k": {"particle_steps_per_s": rate}}))
    (row,) = table.sphere_row(tmp_path)
    assert "median 2.73" in row and "in 2 of 3" in row and row.endswith("| met (median) |")
    (rings,) = table.rings_row(tmp_path)
    assert "not measured" in rings
