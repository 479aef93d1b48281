"""Property: ``taisph evolve --resume`` of a stopped run with any one of its files damaged (a byte flipped,
the file cut short, emptied, overwritten, extended or deleted) either ends exactly as the uninterrupted
run did, or stops with one line naming the file and exit 2 -- never a traceback, a crash or other numbers.

Before the seals (taisph.io.json_seal: the snapshot's ``.json`` holds the SHA-256 of itself, of its
REBOUND ``.bin`` and of the ledger up to it; ``evolve.json`` that of ``system.toml``), REBOUND read a
truncated or emptied ``.bin`` with a RuntimeError traceback and random bytes with a segmentation fault,
a damaged ledger raised a JSONDecodeError, and a digit changed in a snapshot's ``.json`` or in the run's
``system.toml`` was resumed from silently.  Damage to a snapshot or to the ledger is recoverable: the run
falls back to the last snapshot that passes its checks (an uninterrupted run went through it too).
Damage to the run's settings (``evolve.json``, ``system.toml``) is not: one line, exit 2.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taisph.cli import main

from .helpers import tiny_system_toml

# The tiny system of test_evolve_resume (radii inflated ~100x ONLY so that a collision happens early):
# one merger at 27.6 yr; snapshots every 5 yr and one after the collision, 13 in all up to 60 yr.
TINY = tiny_system_toml("tiny", density=1.0e-4, years=60)
ARGS = ["--outcome", "merge", "--realisations", "1", "--no-compare", "--quiet"]
SETTINGS = dict(deadline=None, database=None, suppress_health_check=list(HealthCheck))
MODES = ("flip", "truncate", "empty", "garbage", "append", "delete")


def _result(out: Path) -> dict:
    s = json.loads((out / "report.json").read_text())["systems"][0]
    return {"collisions": s["collisions"], "planets": s["planets"], "t": s["t_yr"],
            "debris": s["water_in_debris_kg"]}


@pytest.fixture(scope="module")
def straight(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("evolve_damage")
    (d / "tiny.toml").write_text(TINY)
    assert main(["evolve", str(d / "tiny.toml"), *ARGS, "--out", str(d / "run")]) == 0
    return d / "run"


def _stopped_copy(straight: Path, dest: Path, last: int) -> list[Path]:
    """``straight`` as a run stopped after snapshot ``last``; the files a resume reads."""
    shutil.copytree(straight, dest)
    for name in ("report.json", "report.txt"):
        (dest / name).unlink()
    shutil.rmtree(dest / "plots")
    snaps = dest / "merge" / "r0" / "snapshots"
    for p in snaps.iterdir():
        if int(p.stem) > last:
            p.unlink()
    return [dest / "evolve.json", dest / "system.toml", dest / "merge" / "r0" / "collisions.json",
            *sorted(snaps.iterdir())]


def _damage(path: Path, mode: str, pos: int, mask: int, seed: int) -> bool:
    """Damage ``path``; False if its bytes did not change."""
    good = path.read_bytes()
    if mode == "delete":
        path.unlink()
        return True
    b = bytearray(good)
    if mode == "flip":
        b[pos % len(b)] ^= mask
    elif mode == "truncate":
        b = b[: pos % len(b)]
    elif mode == "empty":
        b = bytearray()
    elif mode == "garbage":
        b = bytearray((seed * 2654435761 + 97 * i) % 256 for i in range(len(b)))
    else:
        b += b"\x00" * (1 + pos % 64)
    path.write_bytes(bytes(b))
    return bytes(b) != good


def _check(straight: Path, capsys, last: int, which: int, mode: str, pos: int, mask: int,
           seed: int) -> tuple[str, list[str]]:
    """Resume a copy of ``straight`` stopped after snapshot ``last`` with file ``which`` damaged; the
    outcome ("recovered" or "refused") and the lines printed to stderr."""
    expected = _result(straight)
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        files = _stopped_copy(straight, run, last)
        target = files[which % len(files)]
        changed = _damage(target, mode, pos, mask, seed)
        capsys.readouterr()
        rc = main(["evolve", "--resume", str(run), "--quiet"])
        err = capsys.readouterr().err
        lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("[Taichi]")]
        if target.name in ("evolve.json", "system.toml"):
            assert rc in (0, 2), (target, mode, err)
            if rc == 2:
                assert len(lines) == 1 and lines[0].startswith("taisph: error:"), err
                assert target.name in lines[0], (target, lines)
                return "refused", lines
        else:
            assert rc == 0, (target, mode, err)   # a snapshot or the ledger: falls back, never refuses
        assert _result(run) == expected, (target, mode)
        assert "Traceback" not in err
        snap_of_last = target.parent.name == "snapshots" and int(target.stem) == last
        json_gone = target.suffix == ".json" and mode == "delete"   # as killed before it was written: no note
        if changed and snap_of_last and not json_gone:
            assert any(target.name in ln and "resumes from snapshot" in ln for ln in lines), (target, mode, err)
            assert (target.parent / "damaged").is_dir() or mode == "delete"
        return "recovered", lines


CASES = dict(last=st.integers(1, 12), which=st.integers(0, 40), mode=st.sampled_from(MODES),
             pos=st.integers(0, 1 << 20), mask=st.integers(1, 255), seed=st.integers(0, 1 << 16))


@settings(max_examples=12, derandomize=True, **SETTINGS)
@given(**CASES)
def test_a_damaged_file_is_resumed_past_or_refused_in_one_line(straight, capsys, last, which, mode, pos, mask,
                                                               seed) -> None:
    _check(straight, capsys, last, which, mode, pos, mask, seed)


@pytest.mark.parametrize("which, mode, note", [(4 + 2 * 1, "delete", False),    # 00001.json: a kill
                                               (3 + 2 * 1, "delete", True)])    # 00001.bin: missing
def test_a_deleted_last_json_is_a_kill_and_a_deleted_bin_is_noted(straight, capsys, which, mode, note) -> None:
    """Found by the slow run: a last snapshot without its .json is one a kill left unfinished (no note)."""
    outcome, lines = _check(straight, capsys, 1, which, mode, 0, 1, 0)
    assert outcome == "recovered" and any("resumes from snapshot 00000.json" in ln for ln in lines) == note


@pytest.mark.parametrize("mode", ["truncate", "garbage"])
def test_a_damaged_last_binary_falls_back_to_the_snapshot_before(straight, capsys, mode) -> None:
    """The two cases that had crashed: REBOUND's traceback (cut short) and segmentation fault (random bytes)."""
    assert _check(straight, capsys, 10, 3 + 2 * 10, mode, 1000, 1, 7)[0] == "recovered"   # 00010.bin


def test_a_damaged_ledger_falls_back_to_before_the_collision(straight, capsys) -> None:
    outcome, lines = _check(straight, capsys, 12, 2, "truncate", 40, 1, 0)
    assert outcome == "recovered"
    assert any("collisions.json" in ln and "resumes from snapshot 00005.json" in ln for ln in lines), lines


def test_a_system_whose_snapshots_all_fail_starts_again(straight, capsys) -> None:
    """Every .bin gone: every snapshot is set aside and the system starts again from t = 0, to the same end."""
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        files = _stopped_copy(straight, run, 4)
        for f in files:
            if f.suffix == ".bin":
                f.unlink()
        capsys.readouterr()
        assert main(["evolve", "--resume", str(run), "--quiet"]) == 0
        err = capsys.readouterr().err
        assert "none is left" in err and "starts again from t = 0" in err, err
        assert sorted(p.name for p in (run / "merge" / "r0" / "snapshots" / "damaged").iterdir()) == \
            [f"{k:05d}.json" for k in range(5)]
        assert _result(run) == _result(straight)


@pytest.mark.parametrize("which", [0, 1])
def test_damaged_run_settings_are_refused_in_one_line(straight, capsys, which) -> None:
    """A digit changed in evolve.json or system.toml would resume another run: refused."""
    name = ("evolve.json", "system.toml")[which]
    text = (straight / name).read_text()
    pos = text.index("0.15" if which else '"years": ') + (2 if which else 9)   # e_max 0.15 -> 0.25; years
    outcome, lines = _check(straight, capsys, 5, which, "flip", pos, 0x03, 0)
    assert outcome == "refused" and name in lines[0]


@pytest.mark.slow
@settings(max_examples=150, **SETTINGS)
@given(**CASES)
def test_damaged_files_bigger_run(straight, capsys, last, which, mode, pos, mask, seed) -> None:
    _check(straight, capsys, last, which, mode, pos, mask, seed)
