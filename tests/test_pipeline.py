"""The pipeline end to end on a tiny wet-planetesimal collision: SPH -> fragments -> REBOUND -> report
-> plots, stage reuse from the files of the stage before, and the CLI's errors."""

import json
from pathlib import Path

import numpy as np
import pytest

from taisph.cli import main
from taisph.errors import ConfigError, RunDirError
from taisph.nbody.system import load_system
from taisph.pipeline import default_collision_orbit, read_fragment_tables, run_pipeline

from .helpers import scenario

# ~380 particles (spacing 130 km for bodies of 510 and 405 km radius), 300 s: the bodies just touch
TINY = ["setup.spacing=130e3", "simulation.end_time=300.0", "simulation.output_interval=100.0",
        "pipeline.n_samples=8"]
YEARS = 2.0


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pipe") / "run"
    result = run_pipeline(scenario("wet_planetesimals"), "early_disk", out, overrides=TINY, nbody_years=YEARS,
                          log=None)
    return out, result


def _mtimes(out):
    return {p: p.stat().st_mtime_ns for p in [*(out / "snapshots").glob("snap_*.h5"),
                                              *(out / "fragments").glob("*"), *(out / "nbody").glob("*")]}


def test_pipeline_runs_end_to_end(first_run) -> None:
    out, res = first_run
    assert res.stages == {"sph": "ran", "fragments": "ran", "nbody": "ran", "plots": "ran"}
    report = json.loads((out / "report.json").read_text())
    assert report["stages"]["nbody"] == "ran"
    assert (out / "snapshots" / "run.xdmf").is_file()
    assert report["sph"]["t_end_s"] == pytest.approx(300.0, rel=1e-12)
    # mass and water bookkeeping across the stages, each against an independent sum:
    # the fragment finder's total is the sum of the particle masses of the last snapshot (exact sums)
    import h5py

    snaps = sorted((out / "snapshots").glob("snap_*.h5"))
    with h5py.File(snaps[-1]) as f:
        m = f["m"][()]
        water_mat = np.flatnonzero(f.attrs["material_is_water"])
        w = m[np.isin(f["material_type"][()], water_mat)].sum()
    frag = report["fragments"]
    assert frag["total_mass"] == pytest.approx(m.sum(), rel=1e-12)
    assert frag["total_water_mass"] == pytest.approx(w, rel=1e-12)
    # 30 wt% water mantles: the layered set-up gives each body exactly the asked mass fraction
    assert frag["total_water_mass"] / frag["total_mass"] == pytest.approx(0.3, rel=1e-9)
    # the hand-off receives all SPH mass; water is conserved by the N-body bookkeeping to round-off
    water = report["water"]
    assert water["collision"]["sph_mass_kg"] == pytest.approx(m.sum(), rel=1e-12)
    resolved = water["resolved"]
    assert abs(resolved["water_conservation_error_kg"]) <= 1e-9 * resolved["water_initial_kg"]
    assert water["t_end_yr"] == YEARS
    # the water table is printable and names both cases
    assert "resolved collision" in res.table_text and "perfect merging" in res.table_text
    names = {p.name for p in res.plots}
    assert {"slice_00000.png", "slice_00003.png", "fragment_masses.png", "orbits_ae.png",
            "water_history.png"} <= names
    for p in res.plots:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_stages_are_reused_and_redo_cascades(first_run) -> None:
    out, res = first_run
    before = _mtimes(out)
    again = run_pipeline(scenario("wet_planetesimals"), "early_disk", out, overrides=TINY, nbody_years=YEARS,
                         log=None, plots=False)
    assert again.stages["sph"] == "reused" and again.stages["fragments"] == "reused"
    assert again.stages["nbody"] == "reused" and again.stages["plots"] == "skipped"
    assert _mtimes(out) == before                        # nothing upstream of the report was rewritten
    assert again.water_report == res.water_report
    # a changed N-body setting reruns only the N-body stage
    longer = run_pipeline(scenario("wet_planetesimals"), "early_disk", out, overrides=TINY, nbody_years=1.0,
                          log=None, plots=False)
    assert longer.stages["fragments"] == "reused" and longer.stages["nbody"] == "ran"
    assert longer.water_report["t_end_yr"] == 1.0
    # --redo fragments recomputes fragments and everything after it, not the SPH run
    redo = run_pipeline(scenario("wet_planetesimals"), "early_disk", out, overrides=TINY, nbody_years=1.0,
                        redo=["fragments"], log=None, plots=False)
    assert redo.stages["sph"] == "reused"
    assert redo.stages["fragments"] == "ran" and redo.stages["nbody"] == "ran"
    snaps_after = {p: t for p, t in _mtimes(out).items() if p.parent.name == "snapshots"}
    assert snaps_after == {p: t for p, t in before.items() if p.parent.name == "snapshots"}


def test_fragment_tables_read_back(first_run) -> None:
    out, res = first_run
    h5 = sorted((out / "fragments").glob("fragments_*.h5"))[-1]
    aggs, summary = read_fragment_tables(h5, "aggregates")
    frags, _ = read_fragment_tables(h5, "fragments")
    # aggregates are unions of fragments: the masses add up to the same total (exact sums)
    assert aggs.mass.sum() + aggs.excluded.mass[0] == pytest.approx(aggs.totals.mass[0], rel=1e-12)
    assert frags.mass.sum() == pytest.approx(aggs.mass.sum(), rel=1e-12)
    assert summary["n_aggregates"] == len(aggs)


def test_another_scenario_in_the_same_run_dir_is_refused(first_run) -> None:
    out, _ = first_run
    with pytest.raises(RunDirError, match="setup.spacing"):
        run_pipeline(scenario("wet_planetesimals"), "early_disk", out,
                     overrides=[*TINY[1:], "setup.spacing=120e3"], log=None)


def test_default_collision_orbit_picks_the_wettest_embryo_nearest_the_star() -> None:
    system = load_system("early_disk")
    orbit = default_collision_orbit(system, 0.3)
    body = system.body(orbit.body)
    embryos = [b for b in system.bodies if b.kind == "embryo"]
    wettest = max(b.water_fraction for b in embryos)
    assert body.water_fraction == wettest
    assert body.a == min(b.a for b in embryos if b.water_fraction == wettest)
    # a dry pair goes to the innermost of the driest embryos
    dry = system.body(default_collision_orbit(system, 0.0).body)
    assert dry.water_fraction == min(b.water_fraction for b in embryos) and dry.a == min(b.a for b in embryos)
    with pytest.raises(ConfigError, match="no embryo"):
        default_collision_orbit(load_system("solar_giants"), 0.3)


def test_fragments_cli_without_snapshots_exits_2(tmp_path, capsys) -> None:
    (tmp_path / "snapshots").mkdir()
    assert main(["fragments", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds no snapshots" in err[0] and str(tmp_path) in err[0]
    assert main(["fragments", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_fragments_cli_prints_the_summary(first_run, capsys) -> None:
    out, _ = first_run
    assert main(["fragments", str(out), "--snapshot", "0", "--linking-length", "1.5"]) == 0
    text = capsys.readouterr().out
    assert "t = 0 s" in text and "linking length 1.5 h" in text
    assert main(["fragments", str(out), "--snapshot", "x"]) == 2


def test_pipeline_cli_bad_stage_and_system(tmp_path, capsys) -> None:
    assert main(["pipeline", str(scenario("wet_planetesimals")), "--out", str(tmp_path / "a"),
                 "--system", "no_such_preset", *sum((["--set", s] for s in TINY), [])]) == 2
    assert "unknown preset" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="unknown stage"):
        run_pipeline(scenario("wet_planetesimals"), "early_disk", tmp_path / "b", overrides=TINY, redo="report")


def test_bad_collision_orbit_fails_before_the_sph_run(tmp_path) -> None:
    out = tmp_path / "c"
    with pytest.raises(ConfigError, match="pipeline.collision"):
        run_pipeline(scenario("wet_planetesimals"), "early_disk", out, overrides=TINY + ["pipeline.collision.e=1.5"],
                     nbody_years=YEARS, log=None)
    assert not (out / "snapshots").exists()
    with pytest.raises(ConfigError, match="pipeline.collision.body"):
        run_pipeline(scenario("wet_planetesimals"), "early_disk", out,
                     overrides=TINY + ['pipeline.collision={body = "Vulcan"}'], nbody_years=YEARS, log=None)
    assert not (out / "snapshots").exists()


def test_a_full_disk_in_the_plots_stage_keeps_the_stages_before(first_run, tmp_path, monkeypatch, capsys) -> None:
    """A figure meets a full file system (RLIMIT_FSIZE): one line, the stages before reused by the same command
    again, and no half-written PNG (matplotlib's own savefig left a truncated one under the final name)."""
    import shutil

    import taisph.plot as plot_module
    from taisph.io.atomic import is_temp_file

    from .test_io_disk_full import file_size_limit

    out = tmp_path / "run"
    shutil.copytree(first_run[0], out)
    shutil.rmtree(out / "plots")
    real, calls = plot_module.save_figure, []

    def full(fig, path, *args, **kwargs):
        calls.append(path)
        if len(calls) != 2:
            return real(fig, path, *args, **kwargs)
        with file_size_limit(2_000):
            return real(fig, path, *args, **kwargs)

    monkeypatch.setattr(plot_module, "save_figure", full)
    argv = ["pipeline", str(scenario("wet_planetesimals")), "--out", str(out), "--nbody-years", str(YEARS), "--quiet",
            *sum((["--set", o] for o in TINY), [])]
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("taisph: error")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"cannot write {calls[1]}: File too large" in lines[0] and "run the same command again" in lines[0]
    assert not Path(calls[1]).exists() and not [p for p in out.rglob("*") if is_temp_file(p)]
    monkeypatch.setattr(plot_module, "save_figure", real)
    assert main(argv) == 0
    assert "stages: sph reused" in capsys.readouterr().out
    assert Path(calls[1]).is_file()
