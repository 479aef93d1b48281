"""A run stopped half-way and resumed ends with the same state, bit for bit, as one run straight through."""

import numpy as np
import pytest

from taisph.errors import RunDirError, StateError
from taisph.io import list_snapshots, read_snapshot
from taisph.io.conserved import ConservedLog
from taisph.run import Runner

from .helpers import scenario

OVERRIDES = ["setup.spacing=0.4", "simulation.output_interval=0.5", "integrator.reorder_interval=7"]


def test_resume_is_bit_exact(tmp_path) -> None:
    straight = Runner.fresh(scenario("rubber_rings"), tmp_path / "a", OVERRIDES + ["simulation.end_time=2.0"])
    straight.run(progress=False)
    half = Runner.fresh(scenario("rubber_rings"), tmp_path / "b", OVERRIDES + ["simulation.end_time=1.0"])
    half.run(progress=False)
    resumed = Runner.resume(tmp_path / "b", ["simulation.end_time=2.0"])
    summary = resumed.run(progress=False)
    assert summary.t_end == 2.0
    a = straight.sim.checkpoint_arrays()
    b = resumed.sim.checkpoint_arrays()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert straight.sim.step_count == resumed.sim.step_count
    # the same snapshots and the same conserved-quantities log
    sa, sb = list_snapshots(tmp_path / "a"), list_snapshots(tmp_path / "b")
    assert [p.name for p in sa] == [p.name for p in sb]
    da, _ = read_snapshot(sa[-1])
    db, _ = read_snapshot(sb[-1])
    assert np.array_equal(da["x"], db["x"]) and np.array_equal(da["v"], db["v"])
    la, lb = ConservedLog.read(tmp_path / "a" / "conserved.csv"), ConservedLog.read(tmp_path / "b" / "conserved.csv")
    assert np.array_equal(la["time"], lb["time"]) and np.array_equal(la["e_total"], lb["e_total"])


def test_resume_needs_a_run_directory(tmp_path) -> None:
    with pytest.raises(RunDirError, match=str(tmp_path)):
        Runner.resume(tmp_path)


def test_fresh_run_refuses_a_used_directory(tmp_path) -> None:
    Runner.fresh(scenario("rubber_rings"), tmp_path, OVERRIDES + ["simulation.end_time=0.1"])
    with pytest.raises(RunDirError, match="--resume"):
        Runner.fresh(scenario("rubber_rings"), tmp_path, OVERRIDES)


def test_non_finite_state_stops_with_particle_and_snapshot(tmp_path) -> None:
    runner = Runner.fresh(scenario("rubber_rings"), tmp_path, OVERRIDES + ["simulation.end_time=1.0"])
    u = runner.sim.state.get("u")
    pid = runner.sim.state.get("pid")
    u[17] = np.nan
    runner.sim.state.set("u", u)
    with pytest.raises(StateError) as info:
        runner.run(progress=False)
    msg = str(info.value)
    assert f"particle {pid[17]}" in msg and "internal energy" in msg
    assert (tmp_path / "failed_state.h5").is_file()
    # the last good snapshot (the initial one) is intact
    snaps = list_snapshots(tmp_path)
    data, _ = read_snapshot(snaps[-1])
    assert np.all(np.isfinite(data["e"]))


@pytest.mark.parametrize("scheme", ["leapfrog", "rk2_adaptive"])
def test_resume_of_a_self_gravitating_collision_is_bit_exact(tmp_path, scheme) -> None:
    """The loop's kind of run (a collision of two self-gravitating bodies, the neighbour list kept with a
    Verlet skin across steps): a resumed run must sum its pairs in the uninterrupted run's order.  Before
    the checkpoint held the list's build positions, the restored run built the list afresh and its
    snapshots differed from the first output after the resume on (here 6e-16 and 9e-16 m in x, leapfrog and
    rk2_adaptive; 9e-10 m on a 1000-particle loop collision, whose system then went elsewhere)."""
    from tests.test_parallel import TINY

    path = tmp_path / "tiny.toml"
    path.write_text(TINY.replace("ANGLE", "30.0"))
    over = [f'integrator.scheme="{scheme}"']
    Runner.fresh(path, tmp_path / "a", over).run(progress=False)
    Runner.fresh(path, tmp_path / "b", over + ["simulation.end_time=2.0"]).run(progress=False)
    Runner.resume(tmp_path / "b", ["simulation.end_time=6.0"]).run(progress=False)
    sa, sb = list_snapshots(tmp_path / "a"), list_snapshots(tmp_path / "b")
    assert [p.name for p in sa] == [p.name for p in sb] and len(sa) == 13
    for pa, pb in zip(sa, sb, strict=True):
        da, db = read_snapshot(pa)[0], read_snapshot(pb)[0]
        for k in ("x", "v", "rho"):
            assert np.array_equal(da[k], db[k]), (pa.name, k, float(np.max(np.abs(da[k] - db[k]))))


@pytest.mark.parametrize("case", ["rings", "collision"])
def test_a_finished_run_writes_its_damaged_last_snapshot_again(tmp_path, case) -> None:
    """The last snapshot of a finished run damaged on disk: the resume sets it aside and writes it again from
    the checkpoint (written with it), the same file to the last byte; a sweep point or loop collision
    (run_scenario) is then reused instead of failing.  Before, the checkpoint lacked the derived arrays a
    snapshot shows (a_grav differed by up to 5.2e-3 m/s² on the collision), and the point failed in one line."""
    from taisph.parallel.tasks import run_scenario
    from tests.test_parallel import TINY

    if case == "rings":
        path, over = scenario("rubber_rings"), OVERRIDES + ["simulation.end_time=1.0"]
    else:
        path, over = tmp_path / "tiny.toml", ["simulation.end_time=2.0"]
        path.write_text(TINY.replace("ANGLE", "30.0"))
    out = tmp_path / "run"
    run_scenario(path, out, over)
    last = list_snapshots(out)[-1]
    good = last.read_bytes()
    damaged = bytearray(good)
    damaged[len(good) // 2] ^= 0x10
    last.write_bytes(bytes(damaged))
    summary = run_scenario(path, out, over)
    assert summary["state"] == "resumed" and summary["complete"]
    assert last.read_bytes() == good
    assert (out / "snapshots" / "damaged" / last.name).read_bytes() == bytes(damaged)
    assert run_scenario(path, out, over)["state"] == "reused"
