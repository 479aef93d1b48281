"""Reliability of ``taisph run`` / ``validate``: each defect found by probing (issue 13), with its test.

Most tests call the CLI in-process (``cli.main``, the session's CPU runtime) so that they are cheap; the
ones about process start-up (a GPU backend that would crash ``ti.init``, Ctrl-C during imports) start a
real ``taisph`` process.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from taisph import cli, runtime
from taisph.config import load_scenario
from taisph.errors import ConfigError, StateError
from taisph.io import list_snapshots, read_snapshot
from taisph.run import Runner, check_size, estimate_size

from .helpers import scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

RINGS = scenario("rubber_rings")
SOD = scenario("sod")
SMALL = ["setup.spacing=0.4", "simulation.output_interval=0.5", "simulation.end_time=1.0"]


def _main(*args: str, capsys) -> tuple[int, list[str]]:
    """``taisph ARGS`` in-process: (exit status, the lines on stderr that are not Taichi's banner)."""
    rc = cli.main(list(args))
    err = capsys.readouterr().err
    return rc, [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("[Taichi]")]


def _one_error_line(rc: int, lines: list[str], *fragments: str) -> str:
    assert rc == 2, lines
    assert len(lines) == 1, lines
    assert lines[0].startswith("taisph: error:"), lines
    for frag in fragments:
        assert frag in lines[0], (frag, lines[0])
    return lines[0]


def _small_run(out: Path, extra: list[str] | None = None) -> Runner:
    runner = Runner.fresh(RINGS, out, SMALL + (extra or []))
    runner.run(progress=False)
    return runner


# ------------------------------------------------------------------- 2. --overwrite validates first
def test_overwrite_keeps_the_old_run_when_the_new_scenario_fails(tmp_path) -> None:
    out = tmp_path / "run"
    _small_run(out)
    before = sorted(p.name for p in list_snapshots(out))
    with pytest.raises(ConfigError, match="cheese"):
        Runner.fresh(RINGS, out, SMALL + ['bodies.0.material="cheese"'], overwrite=True)
    assert sorted(p.name for p in list_snapshots(out)) == before
    assert (out / "checkpoint.h5").is_file() and (out / "scenario.toml").is_file()


def test_a_failed_set_up_leaves_no_empty_run_directory(tmp_path, capsys) -> None:
    out = tmp_path / "new"
    rc, lines = _main("run", str(RINGS), "--out", str(out), "--set", 'bodies.0.material="cheese"', capsys=capsys)
    _one_error_line(rc, lines, "cheese")
    assert not out.exists()


def test_a_failed_write_leaves_no_run_directory_and_one_line(tmp_path, capsys, monkeypatch) -> None:
    """A read-only output directory (simulated: the test may run as root, who may write anywhere)."""
    import taisph.run as run_module

    def refuse(path, text):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(run_module, "atomic_write_text", refuse)
    out = tmp_path / "ro"
    rc, lines = _main("run", str(RINGS), "--out", str(out), *sum((["--set", o] for o in SMALL), []),
                      capsys=capsys)
    _one_error_line(rc, lines, "Permission denied", str(out))
    assert not out.exists()


def test_a_run_stopped_before_its_first_output_is_told_to_overwrite_not_resume(tmp_path, capsys) -> None:
    """A run killed during its set-up leaves scenario.toml and no checkpoint: the message said "continue it
    with taisph run --resume", which then refused the directory as not resumable."""
    out = tmp_path / "run"
    _small_run(out)
    rc, lines = _main("run", str(RINGS), "--out", str(out), capsys=capsys)
    _one_error_line(rc, lines, "--resume")                       # a checkpoint: resume it
    (out / "checkpoint.h5").unlink()
    rc, lines = _main("run", str(RINGS), "--out", str(out), capsys=capsys)
    line = _one_error_line(rc, lines, "holds no checkpoint", "--overwrite")
    assert "--resume" not in line
    rc, lines = _main("run", "--resume", str(out), capsys=capsys)
    _one_error_line(rc, lines, "not a resumable run directory")
    rc, lines = _main("run", str(RINGS), "--out", str(out), "--overwrite", "--quiet",
                      *sum((["--set", o] for o in SMALL), []), capsys=capsys)
    assert rc == 0 and (out / "checkpoint.h5").is_file()


# -------------------------------------------------------------------- 3. --arch gpu without a GPU
def _gpu_present() -> bool:
    return any(runtime.probe_backend(b)[0] for b in runtime.GPU_BACKENDS)


@pytest.fixture(scope="module")
def no_gpu() -> None:
    if _gpu_present():
        pytest.skip("this machine has a GPU backend: the fallback is not exercised")


def _cli(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "taisph", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout)


def test_arch_gpu_falls_back_to_the_cpu_with_one_line(tmp_path, no_gpu) -> None:
    # Taichi 1.7.4's ti.init(arch=ti.gpu) on this machine is a segmentation fault (exit -11)
    res = _cli("run", str(SOD), "--arch", "gpu", "--quiet", "--out", str(tmp_path / "g"),
               "--set", "simulation.end_time=0.002", "--set", "simulation.output_interval=0.002")
    assert res.returncode == 0, res.stderr
    notes = [ln for ln in res.stderr.splitlines() if "no GPU backend" in ln]
    assert len(notes) == 1 and "running on the CPU" in notes[0], res.stderr
    assert "Traceback" not in res.stderr


def test_arch_cuda_without_cuda_is_refused_in_one_line(tmp_path, no_gpu) -> None:
    res = _cli("run", str(SOD), "--arch", "cuda", "--out", str(tmp_path / "c"))
    err = [ln for ln in res.stderr.splitlines() if ln.strip() and not ln.startswith("[")]
    assert res.returncode == 2, res.stderr
    assert len(err) == 1 and "cuda backend does not start" in err[0], res.stderr
    assert not (tmp_path / "c").exists()


# ----------------------------------------------------------- 4. a damaged snapshot does not block resume
def test_resume_moves_a_truncated_snapshot_aside(tmp_path) -> None:
    out = tmp_path / "run"
    _small_run(out)
    snap = out / "snapshots" / "snap_00001.h5"
    size = snap.stat().st_size
    with open(snap, "r+b") as f:
        f.truncate(size // 2)
    resumed = Runner.resume(out, ["simulation.end_time=1.5"])
    assert any("snap_00001.h5 is damaged" in note for note in resumed.notes), resumed.notes
    assert (out / "snapshots" / "damaged" / "snap_00001.h5").is_file()
    summary = resumed.run(progress=False)
    assert summary.t_end == 1.5
    names = [p.name for p in list_snapshots(out)]
    assert names == ["snap_00000.h5", "snap_00002.h5", "snap_00003.h5"], names
    assert (out / "snapshots" / "run.xdmf").read_text().count("<Grid Name=\"snap_") == 3


# ------------------------------------------------- 5. unphysical initial states; a collapsing time step
@pytest.mark.parametrize("name,override,key,fragment,body", [
    ("sod", "bodies.0.pressure=-1.0", "bodies.0.pressure", "negative pressure", "'left'"),
    ("seed_basalt", "bodies.1.u=-5.0", "bodies.1.u", "tillotson EOS needs u >= 0", "'target'"),
])
def test_unphysical_initial_state_is_refused(capsys, name, override, key, fragment, body) -> None:
    rc, lines = _main("validate", str(scenario(name)), "--set", override, "--set", "setup.spacing=2.0",
                      capsys=capsys) if name == "seed_basalt" else _main("validate", str(SOD), "--set", override,
                                                                          capsys=capsys)
    _one_error_line(rc, lines, key, fragment, body)


@pytest.mark.parametrize("override,key", [("bodies.0.rho=0.0", "bodies.0.rho"), ("bodies.0.rho=-1.0", "bodies.0.rho"),
                                          ("bodies.0.u=nan", "bodies.0.u")])
def test_zero_negative_or_nan_initial_values_are_refused(capsys, override, key) -> None:
    rc, lines = _main("validate", str(SOD), "--set", override, capsys=capsys)
    _one_error_line(rc, lines, key)


def test_a_collapsing_time_step_stops_the_run_naming_limiter_and_particle(tmp_path) -> None:
    """With dt_collapse = 0.5 every stable step of this run counts as collapsed: the guard must fire on the
    first step, name the criterion and a particle, write failed_state.h5 and keep the checkpoint."""
    out = tmp_path / "run"
    runner = Runner.fresh(RINGS, out, SMALL + ["integrator.dt_collapse=0.5"])
    with pytest.raises(StateError) as info:
        runner.run(progress=False)
    msg = str(info.value)
    assert "time step collapsed" in msg and "criterion at particle" in msg and "body '" in msg, msg
    assert (out / "failed_state.h5").is_file() and (out / "checkpoint.h5").is_file()
    with h5py.File(out / "failed_state.h5") as f:
        assert f.attrs["step"] == 1


def test_the_dt_collapse_guard_is_silent_in_a_normal_run(tmp_path) -> None:
    summary = Runner.fresh(RINGS, tmp_path / "run", SMALL).run(progress=False)
    assert summary.t_end == 1.0 and not (tmp_path / "run" / "failed_state.h5").exists()


# ------------------------------------------------------------------------- 6. what --resume may change
def test_resume_refuses_physics_and_geometry_changes(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    _small_run(out)
    before = (out / "scenario.toml").read_text()
    for override, key in (("sph.xsph=0.3", "sph.xsph"), ("bodies.0.shape.r_inner=1.0", "bodies.0.shape.r_inner"),
                          ("setup.spacing=0.2", "setup.spacing")):
        rc, lines = _main("run", "--resume", str(out), "--set", override, capsys=capsys)
        _one_error_line(rc, lines, key, "cannot change on --resume")
    assert (out / "scenario.toml").read_text() == before
    rc, lines = _main("run", str(RINGS), "--resume", str(out), capsys=capsys)
    _one_error_line(rc, lines, "cannot be given with --resume")


def test_resume_takes_a_key_given_the_value_the_run_has(tmp_path, capsys) -> None:
    """A batch script passes the same --set to every attempt: a key that keeps its value changes nothing."""
    out = tmp_path / "run"
    _small_run(out)
    before = (out / "scenario.toml").read_text()
    rc, lines = _main("run", "--resume", str(out), "--set", "sph.xsph=0.5", "--set", "setup.spacing=0.4",
                      "--set", "simulation.end_time=1.5", capsys=capsys)
    assert rc == 0, lines
    after = (out / "scenario.toml").read_text()
    assert [(a, b) for a, b in zip(before.splitlines(), after.splitlines(), strict=True) if a != b] == \
        [("end_time = 1.0", "end_time = 1.5")]


def test_resume_logs_the_allowed_changes_and_keeps_the_record(tmp_path) -> None:
    out = tmp_path / "run"
    _small_run(out)
    before = (out / "scenario.toml").read_text()
    resumed = Runner.resume(out, ["simulation.end_time=2.0", "simulation.output_interval=0.25"])
    resumed.run(progress=False)
    after = (out / "scenario.toml").read_text()
    diff = [(a, b) for a, b in zip(before.splitlines(), after.splitlines(), strict=True) if a != b]
    assert diff == [("end_time = 1.0", "end_time = 2.0"), ("output_interval = 0.5", "output_interval = 0.25")]
    log = tomllib.loads((out / "resume_log.toml").read_text())["resume"]
    assert len(log) == 1 and log[0]["t"] == 1.0
    assert log[0]["changes"] == {"simulation.end_time": {"before": 1.0, "after": 2.0},
                                 "simulation.output_interval": {"before": 0.5, "after": 0.25}}
    times = [float(read_snapshot(p)[1]["time"]) for p in list_snapshots(out)]
    assert np.allclose(times, [0.0, 0.5, 1.0, 1.25, 1.5, 1.75, 2.0]), times


def test_resume_refuses_an_end_time_already_passed(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    _small_run(out)
    rc, lines = _main("run", "--resume", str(out), "--set", "simulation.end_time=0.5", capsys=capsys)
    _one_error_line(rc, lines, "simulation.end_time", "already at t = 1")


# ----------------------------------------------------------------------------------- 7. a size guard
def test_the_particle_estimate_matches_the_built_count() -> None:
    scen = load_scenario(RINGS, ["setup.spacing=0.2"])
    est = estimate_size(scen)
    runner_n = Runner(scen, Path("unused")).sim.n
    assert abs(est.n - runner_n) / runner_n < 0.1, (est.n, runner_n)


def test_a_huge_scenario_is_refused_before_allocation(capsys) -> None:
    rc, lines = _main("validate", str(RINGS), "--set", "setup.spacing=1e-6", capsys=capsys)
    _one_error_line(rc, lines, "setup.spacing", "particles", "GiB", "--max-particles")
    rc, lines = _main("validate", str(RINGS), "--max-particles", "100", capsys=capsys)
    _one_error_line(rc, lines, "the limit is 100")
    scen = load_scenario(RINGS, ["setup.spacing=1e-4"])
    with pytest.raises(ConfigError, match=r"GiB, more than the [0-9.e+]+ GiB (of memory available|that the limit)"):
        check_size(scen, max_particles=None)   # ~1e10 particles: beyond any machine's memory


# ------------------------------------------------------------ 8. one line and exit 2, never a traceback
def test_non_utf8_scenario_file(tmp_path, capsys) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(RINGS.read_bytes().replace(b'name = "rubber_rings"', 'name = "caf\u00e9"'.encode("latin-1")))
    rc, lines = _main("validate", str(path), capsys=capsys)
    _one_error_line(rc, lines, str(path), "not UTF-8")


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_a_scenario_saved_as_utf8_with_bom_is_read(tmp_path, capsys, newline) -> None:
    """Windows editors save "UTF-8 with BOM" (and CRLF): the same scenario (before: 'not valid TOML: Invalid
    statement (at line 1, column 1)', a character the user cannot see)."""
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + RINGS.read_text().replace("\n", newline).encode())
    assert load_scenario(path) == load_scenario(RINGS)
    bad = tmp_path / "bom_latin1.toml"
    bad.write_bytes(b"\xef\xbb\xbf# caf\xe9\n" + RINGS.read_bytes())
    with pytest.raises(ConfigError, match=r"b'\\xe9': not UTF-8 text \(byte 8, line 1\)"):
        load_scenario(bad)


def test_non_utf8_system_file(tmp_path) -> None:
    from taisph.nbody.system import load_system

    path = tmp_path / "system.toml"
    path.write_bytes(b"[star]\nname = \"\xff\"\n")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_system(str(path))


@pytest.mark.parametrize("make_out,fragment", [
    (lambda d: (d / "file").write_text("x") and d / "file", "is a file"),
    (lambda d: d / ("d" * 300), "File name too long"),
])
def test_bad_output_directories(tmp_path, capsys, make_out, fragment) -> None:
    out = make_out(tmp_path)
    rc, lines = _main("run", str(RINGS), "--out", str(out), *sum((["--set", o] for o in SMALL), []), capsys=capsys)
    _one_error_line(rc, lines, fragment)


@pytest.mark.parametrize("args,fragment", [
    (["--threads", "-3"], "runtime.threads = -3"),
    (["--threads", "0"], "runtime.threads = 0"),
    (["--set", "simulation.seed=-1"], "simulation.seed = -1"),
])
def test_bad_numbers_on_the_command_line(tmp_path, capsys, args, fragment) -> None:
    rc, lines = _main("run", str(RINGS), "--out", str(tmp_path / "o"), *args, capsys=capsys)
    _one_error_line(rc, lines, fragment)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args,fragment", [
    (["validate", str(RINGS), "--set", "-:"], "--set: expected one argument"),   # found by the property test
    (["validate", str(RINGS), "--set"], "--set: expected one argument"),
    (["run", str(RINGS), "--no-such-option"], "unrecognized arguments: --no-such-option"),
    (["no-such-command"], "invalid choice: 'no-such-command'"),
])
def test_command_lines_argparse_refuses_are_one_line(capsys, args, fragment) -> None:
    rc, lines = _main(*args, capsys=capsys)
    _one_error_line(rc, lines, fragment)


def test_ctrl_c_during_start_up_exits_130_in_one_line(tmp_path) -> None:
    """SIGINT at several moments of start-up (the import of Taichi, ti.init, set-up, first steps): exit
    130, one line, never a traceback, never ignored.  The delays count from Taichi's banner, which the
    child prints when it imports Taichi (the moment ``cli.main`` already runs): a fixed delay from the
    process start lands, on a loaded machine, in the interpreter's own start-up, before any of our code."""
    # Taichi's import banner, off in taisph's commands unless the environment turns it on (taisph/__init__.py)
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "ENABLE_TAICHI_HEADER_PRINT": "1"}
    for delay in (0.0, 0.3, 0.7, 1.2):
        proc = subprocess.Popen([sys.executable, "-m", "taisph", "run", str(RINGS), "--quiet", "--out",
                                 str(tmp_path / f"r{delay}"), "--set", "setup.spacing=0.2",
                                 # far longer than the last delay: the signal must find the run going
                                 "--set", "simulation.end_time=1.0e5"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                                # a test session started in the background (`cmd &`) ignores SIGINT and its
                                # children inherit that: give the child the default disposition, as a
                                # command typed at a terminal has
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        first = proc.stdout.readline()          # "[Taichi] version ...": printed by `import taichi`
        assert first.startswith("[Taichi]"), first
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=300)
        lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("[Taichi]")]
        assert proc.returncode == 130, (delay, proc.returncode, err)
        assert "Traceback" not in err, (delay, err)
        assert lines[-1] == "taisph: interrupted" or lines[-1].startswith("stopped at t ="), (delay, err)
        assert len([ln for ln in lines if "interrupted" in ln or "stopped at" in ln]) == 1, (delay, err)


def test_ctrl_c_swallowed_during_set_up_still_stops_before_the_first_step(tmp_path, capsys, monkeypatch) -> None:
    """Fault injection: a SIGINT during the set-up whose KeyboardInterrupt a library swallows (as Taichi's
    kernel decorator does inside a bare ``except``, ``kernel_impl._inside_class``) must not be lost: the
    run stops before its first step, status 130, one line; and SIGINT gets its old handler back."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)   # as a command typed at a terminal
    fresh = Runner.fresh
    swallowed = []

    def fresh_with_a_swallowing_library(*args, **kwargs):
        runner = fresh(*args, **kwargs)
        try:
            signal.raise_signal(signal.SIGINT)           # Ctrl-C now, inside a library's bare except
            time.sleep(0.01)
        except BaseException:  # noqa: BLE001 - the library under test swallows everything
            swallowed.append(True)
        return runner

    monkeypatch.setattr(Runner, "fresh", staticmethod(fresh_with_a_swallowing_library))
    try:
        rc, lines = _main("run", str(RINGS), "--quiet", "--out", str(tmp_path / "r"),
                          *[a for o in SMALL for a in ("--set", o)], capsys=capsys)
        after = signal.getsignal(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert swallowed == [True]
    assert rc == 130 and lines[-1].startswith("stopped at t = 0 s"), lines
    assert len([ln for ln in lines if "stopped at" in ln or "interrupted" in ln]) == 1, lines
    assert after is signal.default_int_handler
    ckpt = tmp_path / "r" / "checkpoint.h5"
    assert ckpt.is_file()


# ------------------------------------------------------------------------------------------------ minor
@pytest.mark.parametrize("override,key", [
    ("simulation.dim=true", "simulation.dim"), ("simulation.end_time=true", "simulation.end_time"),
    ('simulation.end_time="1.0"', "simulation.end_time"), ("bodies.0.center=[true, 0.0]", "bodies.0.center"),
])
def test_booleans_and_strings_are_not_numbers(capsys, override, key) -> None:
    rc, lines = _main("validate", str(RINGS), "--set", override, capsys=capsys)
    _one_error_line(rc, lines, key)


def test_too_many_outputs_are_refused(capsys) -> None:
    rc, lines = _main("validate", str(RINGS), "--set", "simulation.output_interval=1e-12", capsys=capsys)
    _one_error_line(rc, lines, "simulation.output_interval", "outputs", "100,000")


@pytest.mark.parametrize("name", ["../x", "a/b", "..", ""])
def test_simulation_name_must_be_a_plain_directory_name(capsys, name) -> None:
    rc, lines = _main("validate", str(RINGS), "--set", f'simulation.name="{name}"', capsys=capsys)
    _one_error_line(rc, lines, "simulation.name", "plain directory name")


def test_a_directory_given_as_the_scenario(tmp_path, capsys) -> None:
    rc, lines = _main("validate", str(tmp_path), capsys=capsys)
    _one_error_line(rc, lines, "is a directory")


def test_the_run_loads_its_scenario_once(tmp_path, capsys, monkeypatch) -> None:
    import taisph.config.loader as loader

    calls = []
    real = loader.read_toml
    monkeypatch.setattr(loader, "read_toml", lambda p: calls.append(p) or real(p))
    rc = cli.main(["run", str(RINGS), "--quiet", "--out", str(tmp_path / "o"), "--set", "simulation.end_time=0.1",
                   "--set", "setup.spacing=0.4"])
    capsys.readouterr()
    assert rc == 0 and len(calls) == 1, calls
    assert os.path.isdir(tmp_path / "o" / "snapshots")


# ------------------------------------------------------------------------- 7. the wall clock set back
def test_a_clock_set_back_during_a_run_changes_no_duration(tmp_path, monkeypatch) -> None:
    """A node's clock stepped back (NTP, a resumed VM) by an hour at every reading: the periodic checkpoint
    still comes at its interval and the summary's wall time and rate stay positive (durations are measured
    on the monotonic clock; before: no periodic checkpoint ever, and a negative wall time)."""
    runner = Runner.fresh(RINGS, tmp_path / "run", SMALL)
    runner.checkpoint_wall = 0.0   # a checkpoint at every step, as if each took longer than the interval
    periodic = []
    write = runner._checkpoint

    def counted(with_output: bool = False) -> None:
        periodic.append(not with_output)
        write(with_output)

    monkeypatch.setattr(runner, "_checkpoint", counted)
    real = time.time
    readings = iter(range(10**9))
    monkeypatch.setattr(time, "time", lambda: real() - 3600.0 * next(readings))
    summary = runner.run(progress=False)
    assert summary.wall_s > 0 and summary.particle_steps_per_s > 0
    assert sum(periodic) >= summary.session_steps - summary.outputs
