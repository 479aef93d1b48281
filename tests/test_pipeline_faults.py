"""Fault injection for ``taisph pipeline``: the pipeline is killed (SIGKILL, in a subprocess) at random points
of every stage, and in each step of a stage's commit, and then run again; the rerun must end with the same
report as a run straight through, exactly (the chain is deterministic on the CPU: the SPH run resumes bit for
bit from its checkpoint, the fragment finder and REBOUND's IAS15 repeat themselves), and at no time may a
stage stamp on disk vouch for outputs that are not the ones it was written with.

Ctrl-C and SIGTERM end with one line naming the stage and what a rerun does, and exit 130.

Kill points are drawn with seeded generators; the default run kills once per stage, the ``slow`` variant
three times per stage and also SIGKILLs the process inside each commit step (``TAISPH_FAULT_POINT``).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import taisph.io.atomic as atomic
from taisph.io.snapshots import list_snapshots
from taisph.pipeline import PipelineStopped, run_pipeline

from .helpers import scenario

ROOT = Path(__file__).resolve().parent.parent
# ~380 particles, 300 s (outputs at 0, 100, 200, 300 s), 2 yr of REBOUND with 8 samples: as tests/test_pipeline.py
TINY = ["setup.spacing=130e3", "simulation.end_time=300.0", "simulation.output_interval=100.0",
        "pipeline.n_samples=8"]
YEARS = 2.0
STAGE_DIRS = ("fragments", "nbody")
# the log line a stage starts with, and the one printed when it has ended (the report stage's: at exit)
MARKS = {"sph": (r"sph: (?!reused)", r"fragments: "), "fragments": (r"fragments: finding", r"fragments: \d"),
         "nbody": (r"nbody: (?!reused)", r"report: writing"), "report": (r"report: writing", None)}
VOLATILE = ("wall_s", "particle_steps_per_s")


def _run(out: Path, **kw):
    kw.setdefault("nbody_years", YEARS)
    return run_pipeline(scenario("wet_planetesimals"), "early_disk", out, overrides=kw.pop("overrides", TINY),
                        log=None, plots=False, **kw)


def _normalised(report: dict, *run_dirs: Path) -> dict:
    """The report without what legitimately differs between two runs: where it is (a copied run directory
    keeps the paths of the original in the outputs of the stages it reuses), how long each stage took,
    which stages were reused, the plot list."""
    text = json.dumps(report)
    for d in run_dirs:
        text = text.replace(str(d), "RUN_DIR")
    data = json.loads(text)

    def drop(x):
        if isinstance(x, dict):
            return {k: drop(v) for k, v in x.items() if k not in VOLATILE}
        if isinstance(x, list):
            return [drop(v) for v in x]
        return x

    data = drop(data)
    for key in ("stages", "plots", "run_dir"):
        data.pop(key, None)
    return data


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """The pipeline straight through (no plots), to compare every interrupted-and-rerun one with."""
    out = tmp_path_factory.mktemp("straight") / "run"
    return out, _run(out)


def _assert_same_report(res, out: Path, straight) -> None:
    s_out, s_res = straight
    expected = _normalised(s_res.report, s_out)
    assert _normalised(res.report, out, s_out) == expected
    assert _normalised(json.loads((out / "report.json").read_text()), out, s_out) == expected
    assert res.table_text == s_res.table_text
    # nothing of an interrupted commit is left beside the stage directories
    assert not [p for p in out.iterdir() if p.name.startswith((".fragments", ".nbody"))]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _assert_consistent(run_dir: Path) -> None:
    """What a kill may leave: every stage stamp on disk lists outputs that are there with its checksums,
    and a report on disk tells the water of the N-body outputs on disk."""
    for name in STAGE_DIRS:
        stamp_path = run_dir / name / "pipeline.json"
        if not stamp_path.is_file():
            continue
        stamp = json.loads(stamp_path.read_text())
        assert stamp["outputs"], stamp_path
        for fname, rec in stamp["outputs"].items():
            p = run_dir / name / fname
            assert p.is_file() and p.stat().st_size == rec["size"] and _sha256(p) == rec["sha256"], p
    report = run_dir / "report.json"
    if report.is_file():
        water = json.loads(report.read_text())["water"]
        assert water == json.loads((run_dir / "nbody" / "report.json").read_text())


# --------------------------------------------------------------------------------------------------
# a commit interrupted at each of its steps (in-process: the commit has no clean-up handlers, so an
# exception raised at a step leaves what a kill there leaves)


class _Crash(BaseException):
    pass


@pytest.mark.parametrize("step", ["written", "aside", "renamed"])
@pytest.mark.parametrize("stage", STAGE_DIRS)
def test_commit_interrupted_at_each_step(straight, tmp_path, monkeypatch, stage, step) -> None:
    """Redo a stage with other settings and stop the commit at ``step``; the rerun with the first settings
    must reuse the old outputs where they survived intact, rerun the stage where they did not, and end
    with the straight run's report."""
    out = tmp_path / "run"
    shutil.copytree(straight[0], out)
    point = f"{stage}:{step}"

    def crash(name: str) -> None:
        if name == point:
            raise _Crash(name)

    monkeypatch.setattr(atomic, "fault_point", crash)
    other = {"nbody_years": 3.0} if stage == "nbody" else {"linking_length": 1.5}
    with pytest.raises(_Crash):
        _run(out, redo=[stage], **other)
    monkeypatch.undo()

    assert not (out / "report.json").exists()            # the old report went when the stage started
    aside = [p for p in out.iterdir() if p.name.startswith(f".{stage}{atomic.ASIDE_MARKER}")]
    temps = [p for p in out.iterdir() if p.name.startswith(f".{stage}{atomic.TEMP_MARKER}")]
    key, old, new = ("nbody_years", YEARS, 3.0) if stage == "nbody" else ("linking_length", 1.0, 1.5)
    if step == "written":       # the new outputs complete beside the old directory, which is untouched
        assert len(temps) == 1 and not aside
        assert json.loads((out / stage / "pipeline.json").read_text())["inputs"][key] == old
    elif step == "aside":       # no directory under the final name: the old one is aside, the new one beside
        assert len(temps) == 1 and len(aside) == 1 and not (out / stage).exists()
    else:                       # the new directory in place, the old one not yet deleted
        assert not temps and len(aside) == 1
        assert json.loads((out / stage / "pipeline.json").read_text())["inputs"][key] == new
    _assert_consistent(out)

    res = _run(out)
    assert res.stages["sph"] == "reused"
    assert res.stages[stage] == ("ran" if step == "renamed" else "reused")
    _assert_same_report(res, out, straight)


def test_a_stamp_is_void_when_an_output_changed(straight, tmp_path) -> None:
    """A stage output rewritten behind the pipeline's back (same name, other content) voids the stamp."""
    out = tmp_path / "run"
    shutil.copytree(straight[0], out)
    hist = out / "nbody" / "history_resolved.csv"
    hist.write_text(hist.read_text() + "\n")
    res = _run(out)
    assert res.stages["fragments"] == "reused" and res.stages["nbody"] == "ran"
    _assert_same_report(res, out, straight)


# --------------------------------------------------------------------------------------------------
# Ctrl-C / SIGTERM: one line per stage, exit 130


@pytest.mark.parametrize("stage", ["sph", "fragments", "nbody", "report"])
def test_interrupt_in_each_stage_says_what_a_rerun_does(straight, tmp_path, stage) -> None:
    """A KeyboardInterrupt at the start line of each stage (the log callback raises it) becomes one line
    naming the stage; the rerun then ends with the straight run's report."""
    out = tmp_path / "run"
    if stage == "sph":
        overrides = TINY
    else:   # the earlier stages are there; the interrupted stage runs because its settings changed
        shutil.copytree(straight[0], out)
        overrides = TINY
    def log(msg: str) -> None:
        if _printed([msg], MARKS[stage][0]):
            raise KeyboardInterrupt

    redo = {"fragments": ["fragments"], "nbody": ["nbody"]}.get(stage)
    with pytest.raises(PipelineStopped) as exc:
        run_pipeline(scenario("wet_planetesimals"), "early_disk", out, overrides=overrides, nbody_years=YEARS,
                     redo=redo, log=log, plots=False)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"stopped in the {stage} stage")
    expected = {"sph": "resume the SPH run", "fragments": "find the fragments again",
                "nbody": "restart the N-body integration from t = 0", "report": "reuse every stage"}[stage]
    assert expected in msg
    _assert_consistent(out)
    res = _run(out)
    _assert_same_report(res, out, straight)


def _cli(out: Path, *args: str, env: dict | None = None) -> tuple[subprocess.Popen, list]:
    cmd = [sys.executable, "-m", "taisph", "pipeline", str(scenario("wet_planetesimals")), "--out", str(out),
           "--system", "early_disk", "--quiet", *sum((["--set", s] for s in TINY), []), *args]
    if "--nbody-years" not in args:
        cmd += ["--nbody-years", str(YEARS)]
    full_env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
                **(env or {})}
    proc = subprocess.Popen(cmd, env=full_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []

    def read() -> None:
        for line in proc.stderr:
            lines.append(line.rstrip("\n"))

    threading.Thread(target=read, daemon=True).start()
    return proc, lines


def _printed(lines: list, pattern: str | None) -> bool:
    return pattern is not None and any(re.match(pattern, ln) for ln in list(lines))


def _wait_for(proc: subprocess.Popen, lines: list, prefix: str, timeout: float = 600.0) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if _printed(lines, prefix):
            return
        if proc.poll() is not None:
            break
        time.sleep(0.005)
    proc.kill()
    proc.wait()
    raise AssertionError(f"the pipeline never printed {prefix!r}: {lines}")


def _finish(proc: subprocess.Popen, timeout: float = 120.0) -> None:
    try:
        proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_sigterm_in_the_nbody_stage_stops_with_one_line(straight, tmp_path) -> None:
    """SIGTERM while REBOUND integrates: exit 130, one line saying the N-body stage restarts on a rerun;
    the earlier N-body outputs are kept, so a rerun with the earlier settings reuses them."""
    out = tmp_path / "run"
    shutil.copytree(straight[0], out)
    proc, lines = _cli(out, "--nbody-years", "200")          # long enough to be inside the integration
    _wait_for(proc, lines, MARKS["nbody"][0])
    time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    _finish(proc)
    assert proc.returncode == 130, lines
    time.sleep(0.1)
    stop = [ln for ln in lines if ln.startswith("stopped")]
    assert stop == [lines[-1]] and "nbody stage" in stop[0] and "restart the N-body integration" in stop[0]
    assert not any("Traceback" in ln for ln in lines)
    _assert_consistent(out)
    res = _run(out)
    assert res.stages["nbody"] == "reused"
    _assert_same_report(res, out, straight)


# --------------------------------------------------------------------------------------------------
# SIGKILL at random points of every stage


def _kill_in(stage: str, out: Path, straight, rng: np.random.Generator, env: dict | None = None) -> str:
    """Start the CLI on ``out`` so that ``stage`` runs, SIGKILL it at a random point of that stage and
    return the stage the kill landed in (the last stage whose start line was printed), with "+" appended
    if that stage had already printed its end line (the kill came right after it)."""
    args = {"fragments": ("--set", "pipeline.linking_length=1.5"), "nbody": ("--nbody-years", "3")}.get(stage, ())
    proc, lines = _cli(out, *args, env=env)
    try:
        if stage == "sph":
            # the SPH run: after output k (of 1, 2) and a random fraction (up to half) of the time to the next
            # one, that time taken from this run's interval before output k, which the next may undercut (a
            # fixed delay overshot the stage's end once the SPH loop became fast); after output 1 at once, as
            # the interval before it holds the kernels' compilation
            k = int(rng.integers(1, 3))
            _wait_for(proc, lines, MARKS["sph"][0])
            seen: dict[int, float] = {}
            while proc.poll() is None and (count := len(list_snapshots(out))) <= k:
                seen.setdefault(count, time.monotonic())
                time.sleep(0.005)
            now = time.monotonic()
            interval = now - seen[k] if k >= 2 and k in seen else 0.0
            time.sleep(rng.uniform(0.0, 0.5) * interval)
        else:
            _wait_for(proc, lines, MARKS[stage][0])
            took = straight[1].wall_s.get(stage, 0.5) if stage != "report" else 2.0
            time.sleep(rng.uniform(0.0, 0.9) * took)
        proc.send_signal(signal.SIGKILL)
        _finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL, lines
    time.sleep(0.05)   # the reader thread has the last lines
    starts = [s for s, (start, _) in MARKS.items() if _printed(lines, start)]
    landed = starts[-1] if starts else "sph"
    return landed + "+" if _printed(lines, MARKS[landed][1]) else landed


def _prepare(stage: str, out: Path, straight) -> None:
    if stage != "sph":
        shutil.copytree(straight[0], out)


def _kill_and_rerun(stage: str, tmp_path: Path, straight, rng, env=None) -> str:
    out = tmp_path / f"killed-{stage}"
    _prepare(stage, out, straight)
    landed = _kill_in(stage, out, straight, rng, env)
    _assert_consistent(out)
    res = _run(out)                                   # the rerun, with the straight run's settings
    _assert_same_report(res, out, straight)
    shutil.rmtree(out)
    return landed


@pytest.mark.parametrize("stage", ["sph", "fragments", "nbody", "report"])
def test_sigkill_at_a_random_point_of_each_stage(straight, tmp_path, stage) -> None:
    rng = np.random.default_rng([20261216, list(MARKS).index(stage)])
    landed = _kill_and_rerun(stage, tmp_path, straight, rng)
    print(f"SIGKILL aimed at {stage}: landed in {landed}")
    assert landed.rstrip("+") in MARKS


@pytest.mark.slow
@pytest.mark.parametrize("stage", ["sph", "fragments", "nbody", "report"])
def test_sigkill_several_times_in_each_stage(straight, tmp_path, stage) -> None:
    rng = np.random.default_rng([7, list(MARKS).index(stage)])
    landed = [_kill_and_rerun(stage, tmp_path, straight, rng) for _ in range(3)]
    print(f"SIGKILL aimed at {stage}: landed in {landed}")
    assert stage in landed or stage + "+" in landed


@pytest.mark.slow
@pytest.mark.parametrize("step", ["written", "aside", "renamed"])
@pytest.mark.parametrize("stage", STAGE_DIRS)
def test_sigkill_inside_each_commit_step(straight, tmp_path, stage, step) -> None:
    """The same as test_commit_interrupted_at_each_step with a real SIGKILL of the CLI process."""
    out = tmp_path / "run"
    shutil.copytree(straight[0], out)
    args = ("--nbody-years", "3") if stage == "nbody" else ("--set", "pipeline.linking_length=1.5")
    proc, lines = _cli(out, *args, env={atomic.FAULT_ENV: f"{stage}:{step}"})
    _finish(proc, timeout=600)
    assert proc.returncode == -signal.SIGKILL, lines
    _assert_consistent(out)
    res = _run(out)
    assert res.stages[stage] == ("ran" if step == "renamed" else "reused")
    _assert_same_report(res, out, straight)


@pytest.mark.parametrize("point", ["logged", "snapshot", "checkpoint"])
def test_sigkill_between_the_writes_of_the_last_output(straight, tmp_path, point) -> None:
    """SIGKILL after each write of the SPH run's last output (its conservation-log row, snapshot, checkpoint;
    fault points of Runner._output): the rerun ends with the straight run's report.  Found by the slow
    random-kill test: the snapshot was written before its row, so a kill between the two left a finished-
    looking run one row short, whose reuse reported another energy error (5.6e-6 against 9.3e-6)."""
    out = tmp_path / "run"
    proc, lines = _cli(out, env={atomic.FAULT_ENV: f"output:3:{point}"})
    _finish(proc, timeout=600)
    assert proc.returncode == -signal.SIGKILL, lines
    _assert_consistent(out)
    res = _run(out)
    assert res.stages["sph"] == ("reused" if point != "logged" else "resumed")
    _assert_same_report(res, out, straight)
