"""benchmarks/targets_table.py: issue 10's table from a targets.sh run, judged row by row.

The stage row reads the summary that ``taisph fragments`` writes (``summary_TAG.json`` of
:func:`taisph.analysis.fragments.analyse_run`); one test makes that file with the package itself, so a change
of its keys that the table would misread fails here.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from taisph.analysis.fragments import analyse_run
from tests.test_fragments import G, lattice, write_snapshot

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "targets_table.py"
pytestmark = pytest.mark.skipif(not SCRIPT.exists(), reason="benchmarks/ not beside the tests")


@pytest.fixture(scope="module")
def table():
    spec = importlib.util.spec_from_file_location("targets_table", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize(("wall", "largest", "water", "verdict"), [
    (58.5, 0.65061, 0.61395, "| met |"),          # the stage's outcome, in time
    (58.5, 0.6541, 0.6180, "| met |"),            # both within 1 %
    (58.5, 0.65061, 0.6070, "| not met |"),       # water retained 1.1 % lower
    (58.5, 0.6580, 0.61395, "| not met |"),       # largest remnant 1.1 % higher
    (80.5, 0.65061, 0.61395, "| not met |"),      # too slow
])
def test_stage_row(tmp_path, table, wall, largest, water, verdict):
    (tmp_path / "stage_start_end_s.txt").write_text(f"1000.0 {1000.0 + wall}\n")
    (tmp_path / "stage_summary.json").write_text(json.dumps(
        {"largest_remnant_mass_fraction": largest, "water_retained_fraction": water}))
    (row,) = table.stage_row(tmp_path)
    assert row.endswith(verdict)
    assert f"{wall:.1f} s" in row and f"{100 * water:.3f} %" in row


def test_stage_row_without_fragment_summary(tmp_path, table):
    (tmp_path / "stage_start_end_s.txt").write_text("0 50\n")
    (row,) = table.stage_row(tmp_path)
    assert row.endswith("| not met |") and "no fragment summary" in row


def test_stage_row_reads_the_summary_taisph_fragments_writes(tmp_path, table):
    """A rocky clump holding a bound icy clump (its remnant) and an escaping icy clump: the largest remnant
    is 64.8e12 of 65.6e12 kg, and it retains half the water (analyse_run, as tests/test_fragments.py)."""
    x = np.concatenate([lattice(4, 1.0), lattice(2, 1.0, (30, 0, 0)), lattice(2, 1.0, (0, 60, 0))])
    m = np.concatenate([np.full(64, 1e12), np.full(8, 1e11), np.full(8, 1e11)])
    v = np.zeros_like(x)
    v[72:, 0] = 100.0
    mat = np.r_[np.zeros(64, int), np.ones(16, int)]
    run = tmp_path / "stage_run"
    write_snapshot(run / "snapshots" / "snap_00001.h5", x, v, m, np.full(80, 1.5), mat, np.zeros(80),
                   ["basalt", "ice"], [False, True], G, t=2.5)
    shutil.copy(analyse_run(run).files["summary"], tmp_path / "stage_summary.json")
    (tmp_path / "stage_start_end_s.txt").write_text("0 50\n")
    (row,) = table.stage_row(tmp_path)
    assert f"largest remnant {100 * 64.8e12 / 65.6e12:.3f} %" in row and "water retained 50.000 %" in row
    assert row.endswith("| not met |")       # far from the stage's own outcome


def test_gravity_rows(tmp_path, table):
    def row(ics, ratio, err, peer_err):
        return {"N": 100000, "ics": ics, "speed_ratio": ratio, "speed_ratio_of_minima": ratio,
                "cpu_ratio": ratio, "taisph_s": 1.0 / ratio, "pytreegrav_s": 1.0,
                "taisph_rms_force_err": err, "pytreegrav_rms_force_err": peer_err}
    rows = [row("plummer", 3.2, 3e-4, 7e-4), row("uniform", 2.2, 7e-4, 3e-3), row("plummer", 3.5, 8e-4, 7e-4)]
    (tmp_path / "gravity_peer.json").write_text(json.dumps({"rows": rows}))
    verdicts = [r.rsplit("|", 2)[1].strip() for r in table.gravity_rows(tmp_path)]
    assert verdicts == ["met", "not met", "not met"]      # the third: faster but less accurate
    # the time with the potential as well is shown beside the headline (accelerations only), not judged
    rows[0].update(speed_ratio_with_potential=2.9, taisph_with_potential_s=1.0 / 2.9)
    (tmp_path / "gravity_peer.json").write_text(json.dumps({"rows": rows}))
    first = table.gravity_rows(tmp_path)[0]
    assert "with the potential as well 2.90× (0.345 s)" in first and first.endswith("| met |")


def test_sphere_and_missing_rows(tmp_path, table):
    for k, (head, base) in enumerate([(5.0e5, 1.5e5), (2.6e5, 1.2e5), (3.0e5, 1.1e5)], start=1):
        for side, rate in (("head", head), ("base", base)):
            (tmp_path / f"sphere_{side}_{k}.json").write_text(
                json.dumps({"basalt_100k": {"particle_steps_per_s": rate}}))
    (row,) = table.sphere_row(tmp_path)
    assert "median 2.73" in row and "in 2 of 3" in row and row.endswith("| met (median) |")
    (rings,) = table.rings_row(tmp_path)
    assert "not measured" in rings
