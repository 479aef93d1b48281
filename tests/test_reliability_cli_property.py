"""Property: any command line of any ``taisph`` command, its options drawn from the command's own parser with
values that are empty, negative, huge, non-finite, non-UTF-8 (a surrogate, as Python decodes such bytes of
``argv``), a NUL byte, 5,000 characters or the paths of broken files, ends in exit 0, or in exit 2 with
one line ``taisph: error: ...`` -- never a traceback (``--help`` exits 0).

Commands that would start a simulation are given no valid input (a scenario file that parses is given to
``validate`` and ``export-swift`` only; a finished run and an evolve run directory to ``fragments`` and
``plot``), so every case ends within seconds.  Found by its first run: ``--max-particles 1e400`` (inf) raised
OverflowError (now: no count limit).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from taisph.cli import _parser, main

from .helpers import scenario, tiny_system_toml
from .test_parallel import TINY


@contextlib.contextmanager
def _chdir(path: Path):
    """contextlib.chdir, which Python 3.10 lacks."""
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


SUBCOMMANDS = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
#: broken inputs, relative to the working directory of each case (made by the fixture)
PATHS = ["nope.toml", "empty.toml", "garbage.bin", "notscen.toml", "dir", "emptydir", "bad.csv", "a\x00b",
         "x" * 5000, "dir/x.txt", ".", "Ärger.toml", "\udcff.toml", "-", "~/nope"]
VALUES = ["", "-1", "0", "2", "1e308", "1e400", "-inf", "nan", "abc", "a=b", "impact.speed=1,2", "x=", "=1",
          "1,2", "0,0", "tcp://127.0.0.1:9", "last", "-0", "[1,2]", "\udcff", "9" * 400,
          "simulation.end_time=1e-300", "bodies.0.material=\udcff", "bodies.99.x=1", "materials.rubber.rho0=-1",
          *PATHS]
VALID = {"validate": ["rings.toml"], "export-swift": ["rings.toml"], "fragments": ["run", "evolve"],
         "plot": ["run", "evolve"]}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("cli_property")
    (d / "empty.toml").write_text("")
    (d / "garbage.bin").write_bytes(bytes((i * 2654435761) % 251 for i in range(3000)))
    (d / "notscen.toml").write_text("a = 1\n")
    (d / "dir").mkdir()
    (d / "dir" / "x.txt").write_text("x")
    (d / "emptydir").mkdir()
    (d / "bad.csv").write_bytes(b"impact.speed\n\x00\xff\n")
    (d / "rings.toml").write_text(scenario("rubber_rings").read_text())
    (d / "tiny.toml").write_text(TINY.replace("ANGLE", "0.0"))
    (d / "system.toml").write_text(tiny_system_toml("tiny", density=1.0e-4, years=30))
    with _chdir(d), contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["run", "tiny.toml", "--out", "run", "--set", "simulation.end_time=1.0", "--quiet"]) == 0
        assert main(["evolve", "system.toml", "--outcome", "merge", "--realisations", "1", "--no-compare",
                     "--quiet", "--out", "evolve"]) == 0
    (d / "tiny.toml").unlink()      # no valid scenario left for the commands that would run one
    (d / "system.toml").unlink()
    return d


@st.composite
def command_lines(draw) -> list[str]:
    name = draw(st.sampled_from(sorted(SUBCOMMANDS)))
    actions = [a for a in SUBCOMMANDS[name]._actions if not isinstance(a, argparse._HelpAction)]
    argv = [name]
    for a in actions:
        if not a.option_strings and draw(st.integers(0, 9)) > 0:
            argv.append(draw(st.sampled_from(PATHS + VALID.get(name, []))))
    options = [a for a in actions if a.option_strings]
    for a in draw(st.lists(st.sampled_from(options), max_size=4)) if options else []:
        argv.append(draw(st.sampled_from(a.option_strings)))
        if a.nargs != 0:
            choices = list(a.choices or [])
            argv.append(draw(st.sampled_from(choices + VALUES) if choices else st.sampled_from(VALUES)))
    return argv


def _check(workdir: Path, argv: list[str]) -> None:
    out, err = io.StringIO(), io.StringIO()
    with _chdir(workdir), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings(record=True) as caught:   # pytest would take them off stderr
        warnings.simplefilter("always")
        try:
            rc = main(argv)
        except SystemExit as exc:      # --help
            rc = exc.code
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip() and not ln.startswith("[Taichi]")]
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], (argv, [str(w.message) for w in caught])
    assert rc in (0, 2), (argv, rc, lines)
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith("taisph: error:"), (argv, lines)


SETTINGS = dict(deadline=None, database=None, suppress_health_check=list(HealthCheck))


@settings(max_examples=80, derandomize=True, **SETTINGS)
@given(argv=command_lines())
@example(argv=["validate", "rings.toml", "--max-particles", "1e400"])
@example(argv=["run", "nope.toml", "--max-particles", "inf"])
def test_any_command_line_ends_in_exit_0_or_one_line_and_exit_2(workdir, argv) -> None:
    _check(workdir, argv)


def test_max_particles_inf_is_no_count_limit(workdir, capsys) -> None:
    with _chdir(workdir):
        assert main(["validate", "rings.toml", "--max-particles", "1"]) == 2
        assert "--max-particles" in capsys.readouterr().err
        assert main(["validate", "rings.toml", "--max-particles", "inf"]) == 0


@pytest.mark.slow
@settings(max_examples=1500, **SETTINGS)
@given(argv=command_lines())
def test_command_lines_bigger_run(workdir, argv) -> None:
    _check(workdir, argv)

