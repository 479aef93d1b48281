"""The memory a run may use includes its batch job's limit (taisph.resources).

Measured on 495fb9e in a cgroup v1 limited to 1 GiB on a machine with 23 GiB available: a run estimated at
2.5 GiB passed the size check and was killed by the out-of-memory killer during its set-up, exit 137 and no
word; the embedded cluster gave each of its 2 workers 12 GiB of budget.  The file-system layouts below are
the kernel's (Documentation/admin-guide/cgroup-v1/memory.rst, cgroup-v2.rst) as Slurm, Docker and a
hybrid systemd host lay them out.
"""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from taisph import resources

ROOT = Path(__file__).resolve().parent.parent
GIB = 2**30
V1_MOUNTS = ("35 25 0:30 / /sys/fs/cgroup/memory rw,nosuid - cgroup cgroup rw,memory\n"
             "36 25 0:31 / /sys/fs/cgroup/cpu rw,nosuid - cgroup cgroup rw,cpu\n"
             "37 25 0:32 / /sys/fs/cgroup/unified rw,nosuid - cgroup2 cgroup2 rw\n")
V2_MOUNTS = "30 25 0:26 / /sys/fs/cgroup rw,nosuid,nodev shared:4 - cgroup2 cgroup2 rw,nsdelegate\n"


def _machine(root: Path, available: int = 200 * GIB, total: int = 256 * GIB, cgroup: str = "", mounts: str = "") -> None:
    (root / "proc/self").mkdir(parents=True, exist_ok=True)
    (root / "proc/meminfo").write_text(f"MemTotal: {total // 1024} kB\nMemFree: 1 kB\n"
                                       f"MemAvailable: {available // 1024} kB\n")
    (root / "proc/self/cgroup").write_text(cgroup)
    (root / "proc/self/mountinfo").write_text("22 1 8:1 / / rw - ext4 /dev/sda1 rw\n" + mounts)


def _group(d: Path, version: int, limit: int | None, usage: int, inactive: int = 0) -> None:
    d.mkdir(parents=True, exist_ok=True)
    if version == 1:
        (d / "memory.limit_in_bytes").write_text(str(limit if limit is not None else 9223372036854771712))
        (d / "memory.usage_in_bytes").write_text(str(usage))
        (d / "memory.stat").write_text(f"cache 5\ninactive_file 1\ntotal_inactive_file {inactive}\n")
    else:
        (d / "memory.max").write_text("max" if limit is None else str(limit))
        (d / "memory.current").write_text(str(usage))
        (d / "memory.stat").write_text(f"anon 5\nfile 9\ninactive_file {inactive}\n")


def test_no_control_group_gives_the_machines_figures(tmp_path) -> None:
    _machine(tmp_path)
    assert resources.memory_available(tmp_path) == resources.Memory(200 * GIB, "of memory available on this machine")
    assert resources.memory_limit(tmp_path).bytes == 256 * GIB


def test_a_slurm_job_on_cgroup_v1(tmp_path) -> None:
    job = "/slurm/uid_1000/job_4242/step_0"
    _machine(tmp_path, cgroup=f"4:memory:{job}\n3:cpu:{job}\n0::/\n", mounts=V1_MOUNTS)
    top = tmp_path / "sys/fs/cgroup/memory"
    _group(top, 1, None, 100 * GIB)
    _group(top / "slurm", 1, None, 90 * GIB)
    _group(top / "slurm/uid_1000", 1, None, 10 * GIB)
    _group(top / "slurm/uid_1000/job_4242", 1, 4 * GIB, 3 * GIB, inactive=GIB)   # --mem=4G, 2 GiB in use
    _group(top / job.lstrip("/"), 1, None, 3 * GIB)
    got = resources.memory_available(tmp_path)
    assert got.bytes == 2 * GIB and "job_4242 (cgroup v1)" in got.source and got.source.startswith("that the limit")
    assert resources.memory_limit(tmp_path).bytes == 4 * GIB


def test_a_job_on_cgroup_v2_and_the_tighter_of_two_limits(tmp_path) -> None:
    job = "/system.slice/slurmstepd.scope/job_7/step_batch/user/task_0"
    _machine(tmp_path, cgroup=f"0::{job}\n", mounts=V2_MOUNTS)
    top = tmp_path / "sys/fs/cgroup"
    parts = job.strip("/").split("/")
    for i in range(len(parts) + 1):
        _group(top.joinpath(*parts[:i]), 2, None, GIB)
    _group(top / "system.slice/slurmstepd.scope/job_7", 2, 8 * GIB, 7 * GIB)          # 1 GiB left
    _group(top / "system.slice/slurmstepd.scope/job_7/step_batch", 2, 6 * GIB, GIB)   # 5 GiB left
    got = resources.memory_available(tmp_path)
    assert got.bytes == GIB and got.source.endswith("job_7 (cgroup v2) leaves")
    assert resources.memory_limit(tmp_path).bytes == 6 * GIB


def test_a_container_sees_its_own_group_at_the_mounts_root(tmp_path) -> None:
    """A cgroup namespace shows the host's path in /proc/self/cgroup, which does not exist in the mount."""
    _machine(tmp_path, cgroup="0::/docker/0123abcd\n", mounts=V2_MOUNTS)
    _group(tmp_path / "sys/fs/cgroup", 2, 2 * GIB, GIB // 2)
    assert resources.memory_available(tmp_path).bytes == GIB + GIB // 2
    _machine(tmp_path, cgroup="4:memory:/docker/0123abcd\n", mounts=V1_MOUNTS)
    _group(tmp_path / "sys/fs/cgroup/memory", 1, 3 * GIB, GIB)
    assert resources.memory_available(tmp_path).bytes == 2 * GIB


def test_unreadable_or_odd_files_fall_back_to_the_machine(tmp_path) -> None:
    _machine(tmp_path, cgroup="garbage\n4:memory\n", mounts="nonsense line\n" + V1_MOUNTS)
    (tmp_path / "sys/fs/cgroup/memory").mkdir(parents=True)
    (tmp_path / "sys/fs/cgroup/memory/memory.limit_in_bytes").write_text("not a number")
    assert resources.memory_available(tmp_path).bytes == 200 * GIB
    assert resources.memory_available(tmp_path / "nothing") is None


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.one_of(st.none(), st.integers(1, 2**40)), st.integers(0, 2**40),
                          st.integers(0, 2**40)), min_size=1, max_size=5),
       st.sampled_from([1, 2]), st.integers(1, 2**41))
def test_the_smallest_room_left_anywhere_up_the_tree_binds(nest, version, machine) -> None:
    """Any chain of nested groups, limited or not, usage above or below its limit, cache above or below
    its usage: what is available is the least of the machine's and each limit less its working set."""
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        names = [f"g{i}" for i in range(len(nest))]
        if version == 1:
            _machine(root, available=machine, cgroup=f"4:memory:/{'/'.join(names)}\n", mounts=V1_MOUNTS)
            top = root / "sys/fs/cgroup/memory"
        else:
            _machine(root, available=machine, cgroup=f"0::/{'/'.join(names)}\n", mounts=V2_MOUNTS)
            top = root / "sys/fs/cgroup"
        _group(top, version, None, 0)
        expect = machine // 1024 * 1024
        for i, (limit, usage, inactive) in enumerate(nest):
            _group(top.joinpath(*names[: i + 1]), version, limit, usage, inactive)
            if limit is not None:
                expect = min(expect, max(limit - max(usage - inactive, 0), 0))
        assert resources.memory_available(root).bytes == expect


def _can_make_a_memory_cgroup() -> bool:
    top = Path("/sys/fs/cgroup/memory")
    return (top / "memory.limit_in_bytes").is_file() and os.access(top, os.W_OK)


@pytest.mark.skipif(not _can_make_a_memory_cgroup(), reason="needs a writable cgroup v1 memory hierarchy (root)")
def test_a_run_too_big_for_its_cgroup_is_refused_in_one_line(tmp_path) -> None:
    group = Path("/sys/fs/cgroup/memory") / f"taisph-test-{uuid.uuid4().hex[:8]}"
    group.mkdir()
    try:
        (group / "memory.limit_in_bytes").write_text(str(GIB))
        argv = [sys.executable, "-m", "taisph", "validate", str(ROOT / "scenarios" / "seed_basalt.toml"),
                "--set", "setup.spacing=0.1"]
        done = subprocess.run(argv, capture_output=True, text=True, timeout=300, cwd=tmp_path,
                              preexec_fn=lambda: (group / "cgroup.procs").write_text(str(os.getpid())))
    finally:
        group.rmdir()
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and f"that the limit of this job's memory control group {group}" in done.stderr


def test_the_embedded_workers_share_the_jobs_limit(monkeypatch) -> None:
    from taisph.parallel import engine

    monkeypatch.setattr(resources, "memory_limit", lambda: resources.Memory(4 * GIB, "of the limit of ..."))
    assert engine.Engine(workers=2)._worker_memory() == 2 * GIB   # Dask's "auto" gave each the machine's half
    monkeypatch.setattr(resources, "memory_limit", lambda: None)
    assert engine.Engine(workers=2)._worker_memory() == "auto"


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity on this platform")
def test_taichi_takes_the_cores_the_process_may_use() -> None:
    """Taichi's default is the machine's core count, whatever the affinity (Slurm's --cpus-per-task)."""
    probe = ("from taisph import runtime; from taisph.evolve.cli import engine_shape; "
             "print(runtime.init().threads, engine_shape(None, None, 4, False), runtime.current().describe())")
    done = subprocess.run([sys.executable, "-c", probe], preexec_fn=lambda: os.sched_setaffinity(0, {min(
        os.sched_getaffinity(0))}), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    # the loop's embedded cluster too: one worker of one thread, not 2 x 1 on the one core
    assert done.stdout.startswith("1 (1, 1) ") and done.stdout.rstrip().endswith("(f64, 1 thread)"), done.stdout
