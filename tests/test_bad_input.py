"""Bad input: one clear line naming file, key and value; exit status 2; no traceback."""

import subprocess
import sys
from pathlib import Path

import pytest

from .helpers import scenario

RINGS = scenario("rubber_rings").read_text()


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "taisph", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


CASES = [
    # (description, text transformation, expected key, expected value fragment)
    ("missing key", lambda t: t.replace("dim = 2\n", ""), "simulation.dim", "None"),
    ("misspelt key", lambda t: t.replace("end_time = 150.0", "end_tme = 150.0"), "simulation.end_tme",
     "did you mean 'end_time'"),
    ("wrong type", lambda t: t.replace("end_time = 150.0", 'end_time = "soon"'), "simulation.end_time", "soon"),
    ("negative spacing", lambda t: t.replace("spacing = 0.1", "spacing = -0.1"), "setup.spacing", "-0.1"),
    ("zero density", lambda t: t.replace('material = "rubber"\n', 'material = "rubber"\nrho = 0.0\n', 1),
     "bodies.0.rho", "0.0"),
    ("negative size", lambda t: t.replace("r_inner = 3.0", "r_inner = -3.0", 1), "bodies.0.shape.r_inner", "-3"),
    ("unknown material", lambda t: t.replace('material = "rubber"', 'material = "cheese"', 1), "cheese", "cheese"),
    ("unknown eos", lambda t: t + '\n[materials.rubber]\neos = "magic"\n', "materials.rubber.eos", "magic"),
    ("non-finite value", lambda t: t.replace("end_time = 150.0", "end_time = nan"), "simulation.end_time", "nan"),
    ("overlapping bodies", lambda t: t.replace("center = [5.0, 0.0]", "center = [-4.0, 0.0]"), "bodies",
     "overlap"),
    ("bad override", None, "setup.spacing", "abc"),
    # spacings whose square overflows or underflows a double (found by test_property_bigger_run)
    ("huge spacing", lambda t: t.replace("spacing = 0.1", "spacing = 1e160"), "spacing", "1e+160"),
    ("tiny spacing", lambda t: t.replace("spacing = 0.1", "spacing = 1e-200"), "spacing", "1e-200"),
]


@pytest.mark.parametrize("desc,transform,key,value", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gives_one_clear_line(tmp_path: Path, desc, transform, key, value) -> None:
    path = tmp_path / "scenario.toml"
    path.write_text(transform(RINGS) if transform else RINGS)
    extra = ["--set", "setup.spacing=abc"] if transform is None else []
    res = _cli("validate", str(path), *extra)
    assert res.returncode == 2, res.stderr
    err = res.stderr.strip().splitlines()
    assert "Traceback" not in res.stderr
    assert len(err) == 1, res.stderr
    line = err[0]
    assert line.startswith("taisph: error:")
    assert str(path) in line and key in line and value in line, line


def test_run_reports_errors_the_same_way(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(RINGS.replace("end_time = 150.0", "end_time = -1.0"))
    res = _cli("run", str(path), "--out", str(tmp_path / "out"))
    assert res.returncode == 2 and "simulation.end_time" in res.stderr and "Traceback" not in res.stderr


def test_missing_file(tmp_path: Path) -> None:
    res = _cli("validate", str(tmp_path / "nope.toml"))
    assert res.returncode == 2 and "nope.toml" in res.stderr and "no such file" in res.stderr
