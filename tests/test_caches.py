"""Caches in a home that cannot be written (read-only, missing, a file): the run goes on with a cache of its
own under the temporary directory, and says so in one line (taisph.caches).

Measured on 495fb9e with ``HOME`` on a read-only file system (and with ``HOME`` a regular file, which any
user can reproduce): ``taisph run`` did every step and printed its summary, then died with SIGSEGV in the
interpreter's exit, exit status 139, as Taichi wrote its kernel cache; a tabulated EOS failed before the
first step with ``OSError: [Errno 30] Read-only file system``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from taisph import caches
from taisph.materials import tables as tb

from .test_eos_tables_real import _write_source

ROOT = Path(__file__).resolve().parent.parent
TAICHI_DEFAULT = "import json, taichi as ti; print(json.dumps(ti.lang.impl.default_cfg().offline_cache_file_path))"


def _env(**extra) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("XDG_CACHE_HOME", caches.TAICHI_CACHE_ENV)}
    return {**env, **extra}


@pytest.mark.parametrize("xdg", [None, "xdg"])
def test_the_taichi_cache_rule_is_taichis(tmp_path, xdg) -> None:
    env = _env(HOME=str(tmp_path / "home"), **({"XDG_CACHE_HOME": str(tmp_path / xdg)} if xdg else {}))
    done = subprocess.run([sys.executable, "-c", TAICHI_DEFAULT], env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    theirs = json.loads(done.stdout.splitlines()[-1])
    ours = subprocess.run([sys.executable, "-c", "from taisph import caches; print(caches.taichi_default_cache())"],
                          env=env, capture_output=True, text=True, timeout=120).stdout.strip()
    assert Path(theirs) == Path(ours)


def test_why_not_writable(tmp_path) -> None:
    assert caches.why_not_writable(tmp_path / "a" / "b") is None and (tmp_path / "a" / "b").is_dir()
    assert not list((tmp_path / "a" / "b").iterdir())   # the probe is removed
    (tmp_path / "file").write_text("x")
    assert caches.why_not_writable(tmp_path / "file" / "cache") == "Not a directory"


def test_an_unwritable_directory_is_replaced_by_the_users_own(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "file").write_text("x")
    got = caches.writable_dir(tmp_path / "file" / "c", "the test cache", "test")
    assert got == caches.user_temp_dir("test") and got.is_dir() and got.is_relative_to(tmp_path / "tmp")
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the test cache" in err and "Not a directory" in err and str(got) in err
    assert caches.writable_dir(tmp_path / "ok", "the test cache", "test") == tmp_path / "ok"


def test_the_taichi_choice_goes_to_the_environment(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    for k in ("XDG_CACHE_HOME", caches.TAICHI_CACHE_ENV):
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert caches.taichi_kernel_cache() and caches.TAICHI_CACHE_ENV not in os.environ   # writable: untouched
    (tmp_path / "home").write_text("x")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert caches.taichi_kernel_cache()
    assert os.environ[caches.TAICHI_CACHE_ENV] == str(caches.user_temp_dir("ticache"))
    monkeypatch.setenv(caches.TAICHI_CACHE_ENV, str(tmp_path / "home" / "x"))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "home" / "tmp"))   # neither can be written
    assert caches.taichi_kernel_cache() is False


def test_an_eos_table_is_built_where_it_can_be(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "file").write_text("x")
    monkeypatch.setenv("TAISPH_CACHE", str(tmp_path / "file" / "cache"))
    src = tmp_path / "synthetic.txt"
    _write_source(src, np.geomspace(10.0, 1e4, 12), np.geomspace(10.0, 1e5, 10))
    out = tb.cached_table(str(src))
    assert out.parent == caches.user_temp_dir("eos") and out.is_file()
    stamp = out.stat().st_mtime_ns
    assert tb.cached_table(str(src)) == out and out.stat().st_mtime_ns == stamp   # found there the next time


def test_a_run_with_a_home_it_cannot_write_ends_well(tmp_path) -> None:
    (tmp_path / "home").write_text("not a directory")
    (tmp_path / "tmp").mkdir()
    done = subprocess.run([sys.executable, "-m", "taisph", "run", str(ROOT / "scenarios" / "sod.toml"), "--set",
                           "setup.spacing=0.01", "--set", "simulation.end_time=0.01", "--quiet", "--out", "R"],
                          cwd=tmp_path, env=_env(HOME=str(tmp_path / "home"), TMPDIR=str(tmp_path / "tmp")),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, (done.returncode, done.stderr)   # 139 (SIGSEGV at exit) before
    assert "Taichi's kernel cache" in done.stderr and "Not a directory" in done.stderr, done.stderr
    assert list((tmp_path / "tmp").glob("taisph-*/ticache/*")), "the kernels were cached in the fallback"


@pytest.mark.slow
def test_a_planet_profile_is_cached_where_it_can_be(tmp_path, monkeypatch) -> None:
    """WoMa's profile (minutes on a cold numba cache) was built and then lost to the OSError of its save."""
    pytest.importorskip("woma")
    from taisph.materials import load_material
    from taisph.setup import planet

    from .test_planet import SPEC

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "file").write_text("x")
    monkeypatch.setenv("TAISPH_CACHE", str(tmp_path / "file" / "cache"))
    mats = [load_material("basalt_sesame"), load_material("iron_sesame")]
    first = planet.build_planet(SPEC, 2000, mats, "basalt_sesame", h_factor=1.3, seed=3).profile
    assert list(caches.user_temp_dir("planets").glob("*.npz"))

    def no_woma(*a, **k):
        raise AssertionError("the cached profile was not found")

    monkeypatch.setattr(planet, "planet_profile", no_woma)
    again = planet.build_planet(SPEC, 2000, mats, "basalt_sesame", h_factor=1.3, seed=3).profile
    np.testing.assert_array_equal(first.rho, again.rho)


def test_a_full_file_system_is_found_in_the_chain_of_an_error() -> None:
    """The commands end without writing the kernel cache when a full file system stopped them, whatever
    error carried it to the top: the OSError itself, one raised from it, or one raised while handling it
    with its context suppressed (``raise ... from None``, as taisph's own messages are)."""
    import errno

    from taisph.errors import WriteError

    def chained(os_errno: int, how: str) -> BaseException:
        try:
            try:
                raise OSError(os_errno, os.strerror(os_errno), "snap_00000.h5")
            except OSError as exc:
                if how == "cause":
                    raise WriteError("cannot write") from exc
                if how == "none":
                    raise WriteError("cannot write") from None
                raise
        except BaseException as top:   # noqa: BLE001 - the error as main() sees it
            return top

    for code in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
        for how in ("itself", "cause", "none"):
            assert caches.file_system_full(chained(code, how)), (code, how)
    for code in (errno.EACCES, errno.EROFS, errno.ENAMETOOLONG):
        assert not caches.file_system_full(chained(code, "cause")), code
    assert not caches.file_system_full(WriteError("no cause")) and not caches.file_system_full(None)
    a, b = RuntimeError("a"), RuntimeError("b")
    a.__context__, b.__context__ = b, a    # a cycle ends the walk
    assert not caches.file_system_full(a)
