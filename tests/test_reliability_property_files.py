"""Property: the other files a user writes -- the system file of ``taisph evolve`` and of ``taisph pipeline
--system``, and a sweep's grid file -- either load or fail with exactly one :class:`ConfigError` line that
names the file, the key and the value; never another exception (the scenario files have their own property,
test_reliability_property.py).

The cases start from the shipped files (scenarios/evolve_embryos.toml, the presets) and change them the way
a user's edit can: any table, list item or value replaced by a value of any type (numbers at and beyond
their range, non-finite, huge integers, strings, booleans, nested lists and tables), deleted, or joined by
an unknown key.  A system that loads must also give what the run does next: the loop's settings, a finite
positive time step and the REBOUND simulation of a realisation (evolve), or the bodies' states (pipeline).
"""

from __future__ import annotations

import copy
import math
import tempfile
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from taisph.campaign.points import read_grid
from taisph.config.loader import read_toml
from taisph.errors import ConfigError, TaisphError
from taisph.evolve.loop import initial_simulation, loop_settings
from taisph.evolve.system import load_evolve_system
from taisph.nbody.handoff import system_bodies
from taisph.nbody.system import PRESET_DIR, load_system

from .helpers import scenario
from .test_reliability_property import ANY_SCALAR, ANY_VALUE

# a numpy warning would be a second line on stderr: every case must be refused (or computed) without one
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

EVOLVE_BASE = read_toml(scenario("evolve_embryos"))
PRESETS = {p.stem: read_toml(p) for p in sorted(PRESET_DIR.glob("*.toml"))}
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True, database=None)

NUMBERS = st.one_of(st.floats(), st.integers(-(2**64), 2**64),
                    st.sampled_from([0, -1, 1, 0.0, -0.0, 1e-300, 1e300, -1e300, 0.5, 2, 1000, 2**63]))
VALUES = st.one_of(NUMBERS, NUMBERS, ANY_VALUE)


def _paths(node, prefix: tuple = ()) -> list[tuple]:
    """Every table key and list index below ``node``, as paths from it."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    out = []
    for k, v in items:
        out.append((*prefix, k))
        out.extend(_paths(v, (*prefix, k)))
    return out


@st.composite
def edited(draw, base: dict) -> dict:
    """``base`` with one to four edits: a value replaced, a key or list item deleted, an unknown key added."""
    data = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 4))):
        paths = _paths(data)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = data
        for k in path[:-1]:
            parent = parent[k]
        action = draw(st.sampled_from(["set", "set", "set", "delete", "unknown"]))
        if action == "set":
            parent[path[-1]] = draw(VALUES)
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(["bogus", "Mass", "a_au", "water", "n "]))] = draw(ANY_SCALAR)
    return data


def _write(data: dict, tmp: str) -> Path | None:
    path = Path(tmp) / "system.toml"
    try:
        path.write_text(tomli_w.dumps(data))
    except (TypeError, ValueError):     # not representable in TOML (tomli_w refuses it): no such file exists
        return None
    return path


def _one_line(exc: TaisphError) -> None:
    assert isinstance(exc, ConfigError), (type(exc), exc)
    assert "\n" not in str(exc), str(exc)


@settings(max_examples=150, **SETTINGS)
@example(data={**EVOLVE_BASE, "seed": -1})                              # numpy refused it: ValueError
@example(data={**EVOLVE_BASE, "disk": {**EVOLVE_BASE["disk"], "n": 2**62}})   # hung building the disk
@example(data={k: v for k, v in EVOLVE_BASE.items() if k != "disk"})        # no body: min() of nothing
@example(data={**EVOLVE_BASE, "disk": {**EVOLVE_BASE["disk"], "e_max": -0.0}})  # numpy: high - low < 0
@example(data={**EVOLVE_BASE, "disk": {**EVOLVE_BASE["disk"], "sigma_power": 1e4}})  # inf masses, warnings
@example(data={**EVOLVE_BASE, "evolve": {**EVOLVE_BASE["evolve"], "\n": False}})  # a key "\n": two lines
@example(data={**EVOLVE_BASE, "star": {**EVOLVE_BASE["star"], "mass": 1e-300}})  # 0 M_sun: ZeroDivisionError
@given(data=edited(EVOLVE_BASE))
def test_evolve_system_file_loads_or_fails_in_one_line(data) -> None:
    _evolve_case(data)


def _loaded(raw: dict, loader):
    """``loader(file)`` on ``raw`` written as TOML, or None where it refused it (in one line, checked) or TOML
    cannot hold it."""
    with tempfile.TemporaryDirectory() as tmp:
        path = _write(raw, tmp)
        if path is None:
            return None
        try:
            return loader(path)
        except TaisphError as exc:
            _one_line(exc)
            return None


def _evolve_case(data: dict) -> None:
    es = _loaded(data, load_evolve_system)
    if es is not None:
        run = loop_settings(es)
        assert math.isfinite(run["dt_code"]) and run["dt_code"] > 0, run["dt_code"]
        assert math.isfinite(run["years"]) and run["years"] > 0
        for k in (0, 1):
            sim, inventory = initial_simulation(es, k, run["integrator"], run["dt_code"], run["radius_factor"])
            assert sim.N == len(es.system.bodies) + 1 and set(inventory) == {b.name for b in es.system.bodies}


@settings(max_examples=100, **SETTINGS)
@given(name=st.sampled_from(sorted(PRESETS)), data=st.data())
def test_system_file_loads_or_fails_in_one_line(name, data) -> None:
    _system_case(data.draw(edited(PRESETS[name])))


def _system_case(raw: dict) -> None:
    spec = _loaded(raw, load_system)
    if spec is not None:
        star, states = system_bodies(spec)
        for b in states:
            assert all(math.isfinite(v) for v in (*b.x, *b.v, b.m, b.r)), b


@pytest.mark.parametrize("disk", [{"a_max": 1.221968555828621e158},   # sqrt(lo * hi) overflowed: a warning
                                  {"sigma_power": 1e4},                  # inf masses (and warnings)
                                  {"n": 0}, {"n": 10**9},
                                  {"sigma_1au": 0.0},                     # named, not as an annulus mass
                                  {"density": 1e-300}])                   # radius inf (seed 34 of the slow run)
def test_system_file_cases_found_by_the_bigger_run(disk) -> None:
    """Each of these loaded with a traceback, a numpy warning, a hang or an infinite radius before; now one
    ConfigError line naming the disk's key."""
    raw = copy.deepcopy(PRESETS["early_disk"])
    raw["disk"].update(disk)
    with tempfile.TemporaryDirectory() as tmp:
        with pytest.raises(ConfigError) as exc:
            load_system(_write(raw, tmp))
    _one_line(exc.value)
    key = exc.value.key                         # disk.KEY, or "disk -> BODY.KEY" where a body's check refuses it
    assert key.startswith("disk") and key.rsplit(".", 1)[-1] in {*disk, "a_min"}, exc.value


def test_a_disk_with_e_max_minus_zero_is_a_circular_disk() -> None:
    """e_max = -0.0 equals 0 (it passes 0 <= e_max); numpy's uniform(0, -0.0) raised ValueError."""
    raw = copy.deepcopy(PRESETS["early_disk"])
    raw["disk"].update(e_max=-0.0, inc_max=-0.0)
    with tempfile.TemporaryDirectory() as tmp:
        spec = load_system(_write(raw, tmp))
    disk = [b for b in spec.bodies if b.name.startswith(raw["disk"].get("name_prefix", "embryo"))]
    assert disk and all(b.e == 0.0 and b.inc == 0.0 for b in disk)


CELLS = st.one_of(st.text(max_size=8), st.sampled_from(["", " ", '"', '""', "1,2", "[1,2]", "#", "\x00", "é"]))


@settings(max_examples=150, **SETTINGS)
@given(rows=st.lists(st.lists(CELLS, max_size=4), max_size=4),
       header=st.lists(st.sampled_from(["impact.speed", "impact.angle", "", "a..b", "x", "impact.speed "]),
                       max_size=3))
def test_grid_file_reads_or_fails_in_one_line(header, rows) -> None:
    lines = [",".join(header)] + [",".join(r) for r in rows]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "grid.csv"
        path.write_text("\n".join(lines), encoding="utf-8", errors="surrogatepass")
        try:
            points = read_grid(path)
        except TaisphError as exc:
            _one_line(exc)
            return
        assert points and all(set(p.values) == set(points[0].values) for p in points)


NUMBERS = st.one_of(st.integers(-10**6, 10**6).map(str),
                    st.floats(-1e6, 1e6, allow_nan=False).map(lambda x: f"{x:.6g}"))


@settings(max_examples=100, **SETTINGS)
@given(values=st.lists(st.lists(NUMBERS, min_size=2, max_size=2), min_size=1, max_size=5),
       sep=st.sampled_from([",", ";", "\t"]), bom=st.booleans(), newline=st.sampled_from(["\n", "\r\n"]),
       skipped=st.lists(st.sampled_from(["", "# a note", "  ", "#"]), max_size=6), at=st.data())
def test_a_grid_as_a_spreadsheet_writes_it_gives_the_same_points(values, sep, bom, newline, skipped, at) -> None:
    """Excel's "CSV UTF-8" starts with a byte-order mark and ends lines with CRLF; where the decimal mark is a
    comma it separates with ';' (and a tab-separated export with tabs): the same points as a plain comma file,
    and errors name the file's own line numbers with blank and comment lines anywhere."""
    header = ["impact.speed", "impact.angle_deg"]
    plain = [",".join(header)] + [",".join(r) for r in values]
    lines = [sep.join(header)] + [sep.join(r) for r in values]
    for extra in skipped:
        lines.insert(at.draw(st.integers(0, len(lines))), extra)
    bad = at.draw(st.integers(1, len(lines)))   # a row with one value too few, at this (0-based) position
    with tempfile.TemporaryDirectory() as tmp:
        ref, path = Path(tmp) / "plain.csv", Path(tmp) / "sheet.csv"
        ref.write_text("\n".join(plain))
        path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + newline.join(lines).encode())
        assert [p.values for p in read_grid(path)] == [p.values for p in read_grid(ref)]
        if not any(sep in line for line in lines[:bad] if line.strip() and not line.lstrip().startswith("#")):
            return   # the short row would come before the header
        path.write_bytes(newline.join(lines[:bad] + ["1500"] + lines[bad:]).encode())
        with pytest.raises(ConfigError) as exc:
            read_grid(path)
        assert exc.value.key == f"line {bad + 1}" and "1 values for 2 columns" in str(exc.value)


def test_a_decimal_comma_in_a_semicolon_grid_is_named() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "grid.csv"
        path.write_text("impact.speed;impact.angle_deg\n1500;22,5\n")
        with pytest.raises(ConfigError, match=r"impact.angle_deg \(line 2\) = '22,5': a decimal comma.*22\.5"):
            read_grid(path)
        path.write_text("impact.speed;impact.angle_deg,x\n1500;0\n")
        with pytest.raises(ConfigError, match="mixes separators"):
            read_grid(path)


@pytest.mark.slow
@settings(max_examples=600, **{**SETTINGS, "derandomize": False})
@given(evolve=edited(EVOLVE_BASE), name=st.sampled_from(sorted(PRESETS)), data=st.data())
def test_property_files_bigger_run(evolve, name, data) -> None:
    _evolve_case(evolve)
    _system_case(data.draw(edited(PRESETS[name])))
