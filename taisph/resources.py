"""What a run may use of its machine: memory and cores, the limits of the batch job it runs in included.

A batch job gets a share of its node: Slurm's ``--mem=4G`` on a node of 256 GB, a Kubernetes pod's limit, a
Docker container's ``--memory``.  Linux enforces it through the job's memory control group (cgroup v1 or v2),
and ``/proc/meminfo`` does not show it: ``MemAvailable`` is the node's.  Measured on 495fb9e in a cgroup v1
limited to 1 GiB (``memory.limit_in_bytes``) on a machine with 23 GiB available: a run estimated at 2.5 GiB
(``seed_basalt.toml`` at ``setup.spacing = 0.1``, ~1e6 particles) passed the size check and was killed by
the kernel's out-of-memory killer during its set-up, exit 137, without a word.  Dask's own limit for the
workers of an embedded cluster (``distributed.system.MEMORY_LIMIT``) reads only the control group at the
root of the cgroup file system, a container's, not the nested one a batch system creates for each job.

:func:`memory_available` is the smallest of ``MemAvailable`` and, for the process's own control group and each
of its ancestors, its limit less its working set (usage less the inactive file cache, which the kernel
reclaims before it kills: the working set as ``kubectl top`` and ``docker stats`` count it).
:func:`memory_limit`
is the smallest of the machine's memory and the limits themselves.  Linux only; elsewhere the machine's
figures (``sysconf``) or ``None``.

cgroup v1: ``memory.limit_in_bytes``, ``memory.usage_in_bytes``, ``total_inactive_file`` of ``memory.stat``;
cgroup v2: ``memory.max``, ``memory.current``, ``inactive_file`` (the kernel's
Documentation/admin-guide/cgroup-v1/memory.rst and cgroup-v2.rst).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

#: a cgroup v1 limit at or above this is "no limit" (the kernel reports 2**63 rounded down to a page)
NO_LIMIT = 2**60


@dataclass(frozen=True)
class Memory:
    """Bytes, and where the figure comes from, as a message goes on after "the N GiB ..."."""

    bytes: int
    source: str


@dataclass(frozen=True)
class _Group:
    path: Path
    version: int


def _mounts(root: Path) -> list[tuple[str, str, str, str]]:
    """(mount root, mount point, file-system type, super options) of each cgroup file system."""
    out = []
    try:
        lines = (root / "proc/self/mountinfo").read_text().splitlines()
    except OSError:
        return out
    for line in lines:
        head, sep, tail = line.partition(" - ")
        fields, rest = head.split(), tail.split()
        if sep and len(fields) >= 5 and len(rest) >= 3 and rest[0] in ("cgroup", "cgroup2"):
            out.append((fields[3], fields[4], rest[0], rest[2]))
    return out


def _groups(root: Path = Path("/")) -> list[_Group]:
    """The memory control groups that bound this process: its own and its ancestors, innermost first."""
    try:
        lines = (root / "proc/self/cgroup").read_text().splitlines()
    except OSError:
        return []
    groups = []
    for mount_root, point, fstype, options in _mounts(root):
        for line in lines:
            hid, _, rest = line.partition(":")
            controllers, _, path = rest.partition(":")
            if fstype == "cgroup2" and hid == "0" and controllers == "":
                version = 2
            elif fstype == "cgroup" and "memory" in controllers.split(",") and "memory" in options.split(","):
                version = 1
            else:
                continue
            if mount_root != "/" and (path == mount_root or path.startswith(mount_root.rstrip("/") + "/")):
                path = path[len(mount_root.rstrip("/")):]
            top = root / point.lstrip("/")
            here = top / path.lstrip("/")
            if not here.is_dir():   # a cgroup namespace shows another path: the mount's root is ours
                here = top
            while True:
                groups.append(_Group(here, version))
                if here == top or top not in here.parents:
                    break
                here = here.parent
    return groups


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    if text == "max":
        return None
    try:
        value = int(text)
    except ValueError:
        return None
    return None if value >= NO_LIMIT else value


def _inactive_file(group: _Group) -> int:
    key = "total_inactive_file" if group.version == 1 else "inactive_file"
    try:
        for line in (group.path / "memory.stat").read_text().splitlines():
            name, _, value = line.partition(" ")
            if name == key:
                return int(value)
    except (OSError, ValueError):
        pass
    return 0


def _limit_and_use(group: _Group) -> tuple[int, int] | None:
    names = ("memory.limit_in_bytes", "memory.usage_in_bytes") if group.version == 1 else \
        ("memory.max", "memory.current")
    limit = _read_int(group.path / names[0])
    if limit is None:
        return None
    used = _read_int(group.path / names[1]) or 0
    return limit, max(used - _inactive_file(group), 0)


def _meminfo(root: Path, key: str) -> int | None:
    try:
        with open(root / "proc/meminfo") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _sysconf(name: str) -> int | None:
    try:
        return os.sysconf(name) * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _least(root: Path, key: str, pages: str, machine: str, of_group) -> Memory | None:
    """The least of the machine's figure (``/proc/meminfo``'s ``key``, else ``sysconf(pages)``) and
    ``of_group(limit, working set, group)`` for each control group with a limit."""
    figure = _meminfo(root, key)
    if figure is None and root == Path("/"):
        figure = _sysconf(pages)
    found = [Memory(figure, machine)] if figure is not None else []
    for g in _groups(root):
        limit_and_use = _limit_and_use(g)
        if limit_and_use is not None:
            found.append(of_group(*limit_and_use, g))
    return min(found, key=lambda m: m.bytes) if found else None


def _named(g: _Group) -> str:
    return f"this job's memory control group {g.path} (cgroup v{g.version})"


def memory_available(root: Path = Path("/")) -> Memory | None:
    """Bytes a new allocation may take before the kernel refuses it or kills the process (module doc)."""
    return _least(root, "MemAvailable", "SC_AVPHYS_PAGES", "of memory available on this machine",
                  lambda limit, used, g: Memory(max(limit - used, 0), f"that the limit of {_named(g)} leaves"))


def memory_limit(root: Path = Path("/")) -> Memory | None:
    """The most memory this process may ever hold: the machine's, or a control group's limit if smaller."""
    return _least(root, "MemTotal", "SC_PHYS_PAGES", "of this machine's memory",
                  lambda limit, used, g: Memory(limit, f"of the limit of {_named(g)}"))


def usable_cores() -> int:
    """The CPUs this process may run on: its affinity (Slurm's ``--cpus-per-task``, ``taskset``, ``numactl``)
    and its control group's CPU quota (a container's ``--cpus``), which ``os.cpu_count()`` ignores (Dask's
    ``dask.system.cpu_count``).  Taichi's own default is the machine's count: on a node of 128 cores with 2
    of them given to the job, 128 threads would share 2 cores (measured here with ``taskset -c 0``: the
    rubber rings at 2.6e5 particle-steps/s on 2 threads against 2.75e5 on 1, and "2 threads" reported)."""
    import dask.system

    return max(1, dask.system.cpu_count())


__all__ = ["Memory", "NO_LIMIT", "memory_available", "memory_limit", "usable_cores"]
