"""Property: every scenario file and every ``--set`` override either validates or fails with exactly one
line and exit status 2 — never a traceback (issue 13, "fix the class").

The cases are generated from the schema itself: the pydantic models of :mod:`taisph.config.schema` are
walked to every key (bodies, materials and shapes included), and each key gets a valid value of its type
and range, a value of a wrong type, an out-of-range or non-finite number, or a bad string; besides these,
unknown keys, malformed override text and non-UTF-8 bytes in the file.  Validation runs in-process through
``cli.main(["validate", ...])``; any exception other than the CLI's own one-line error fails the test.

The default run draws a bounded number of cases (``max_examples``); ``-m slow`` runs a bigger one.
"""

from __future__ import annotations

import math
import tempfile
import typing
from pathlib import Path

import annotated_types as at
import pytest
import tomli_w
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from taisph import cli
from taisph.config.loader import apply_overrides, read_toml
from taisph.config.schema import Scenario
from taisph.errors import ConfigError

from .helpers import scenario

BASE_FILE = scenario("rubber_rings")
# a coarse copy of the rings (276 particles), so that a case that validates builds its bodies quickly
BASE = read_toml(BASE_FILE)
BASE["setup"]["spacing"] = 0.4
MAX_PARTICLES = "20000"   # cases asking for more are refused by the size guard (one line, exit 2) unbuilt

COUNT = {"cases": 0, "valid": 0, "refused": 0}


# ------------------------------------------------------------------------------------------ the schema walk
def _models_in(annotation) -> list[type[BaseModel]]:
    out = []
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        out.append(annotation)
    for arg in typing.get_args(annotation):
        out.extend(_models_in(arg))
    return out


def _leaves(model: type[BaseModel], prefix: str = "") -> list[tuple[str, object]]:
    """(dotted key, annotation) of every field reachable from ``model`` (lists at index 0 and 1)."""
    out = []
    for name, field in model.model_fields.items():
        key = f"{prefix}{name}"
        ann = field.annotation
        out.append((key, field))
        origin = typing.get_origin(ann)
        for sub in _models_in(ann):
            if name == "materials":
                continue
            if origin is list or any(typing.get_origin(a) is list for a in typing.get_args(ann)):
                for i in (0, 1):
                    out.extend(_leaves(sub, f"{key}.{i}."))
            else:
                out.extend(_leaves(sub, f"{key}."))
    return out


LEAVES = _leaves(Scenario)
# keys inside free-form tables: the shape (make_shape checks it) and a material override (the library
# loader checks it)
FREEFORM = [f"bodies.{i}.shape.{k}" for i in (0, 1) for k in ("type", "radius", "r_inner", "r_outer", "size",
                                                               "length", "a", "b", "c", "height", "bogus")]
FREEFORM += [f"materials.rubber.{k}" for k in ("library", "eos", "rho0", "bulk_modulus", "shear_modulus",
                                               "gamma", "weibull_k", "weibull_m", "yield_stress", "bogus")]
FREEFORM += ["bodies.0.layers", "materials.extra.library", "bodies.0.material"]

# ----------------------------------------------------------------------------------------- the values
ANY_SCALAR = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1, 0.0, -0.0, 1e-300, 1e300, -1e300, 1e-12, 2**63]),
    st.text(max_size=20),
    st.sampled_from(["", "../x", "a/b", "..", "\x00", "x" * 400, "café", "rubber", "basalt", "ring", "gpu"]),
)
ANY_VALUE = st.recursive(ANY_SCALAR, lambda inner: st.one_of(
    st.lists(inner, max_size=4),
    st.dictionaries(st.text(min_size=1, max_size=8), inner, max_size=3)), max_leaves=6)


def _bounds(field) -> dict:
    kw = {}
    for m in field.metadata:
        if isinstance(m, at.Gt):
            kw["min_value"], kw["exclude_min"] = float(m.gt), True
        elif isinstance(m, at.Ge):
            kw["min_value"] = float(m.ge)
        elif isinstance(m, at.Lt):
            kw["max_value"], kw["exclude_max"] = float(m.lt), True
        elif isinstance(m, at.Le):
            kw["max_value"] = float(m.le)
    return kw


def _typed(annotation, field) -> st.SearchStrategy:
    """Values of the field's own type, in and around its range."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if annotation is bool:
        return st.booleans()
    if origin is typing.Literal:
        return st.sampled_from(args)
    if origin in (typing.Union,) or type(annotation).__name__ == "UnionType":
        return st.one_of([_typed(a, field) for a in args if a is not type(None)])
    if origin is list:
        item = _typed(args[0], field) if args else ANY_SCALAR
        return st.lists(item, min_size=0, max_size=4)
    if annotation is float:
        kw = _bounds(field)
        lo, hi = kw.get("min_value", -1e6), kw.get("max_value", 1e6)
        inside = st.floats(min_value=lo, max_value=hi, exclude_min=kw.get("exclude_min", False),
                           exclude_max=kw.get("exclude_max", False), allow_nan=False)
        return st.one_of(inside, st.floats(min_value=-1e6, max_value=1e6), st.just(lo), st.just(hi))
    if annotation is int:
        kw = _bounds(field)
        lo = int(kw.get("min_value", -(10**6)))
        return st.one_of(st.integers(min_value=lo - 2, max_value=lo + 10**6), st.integers())
    if annotation is str:
        return st.text(max_size=30)
    return ANY_VALUE


def _field_value(field) -> st.SearchStrategy:
    return st.one_of(_typed(field.annotation, field), ANY_VALUE)


def _toml_literal(value) -> str | None:
    """``value`` as the right-hand side of a TOML assignment, or None if TOML cannot hold it."""
    try:
        text = tomli_w.dumps({"v": value})
    except (TypeError, ValueError):
        return None
    return text.split("=", 1)[1].strip() if text.startswith("v =") else None


@st.composite
def override(draw) -> str:
    kind = draw(st.sampled_from(["schema", "schema", "schema", "freeform", "unknown", "raw"]))
    if kind == "schema":
        key, field = draw(st.sampled_from(LEAVES))
        value = draw(_field_value(field))
    elif kind == "freeform":
        key = draw(st.sampled_from(FREEFORM))
        value = draw(ANY_VALUE)
    elif kind == "unknown":
        table = draw(st.sampled_from(["", "simulation.", "sph.", "bodies.0.", "integrator.", "impact.", "relax."]))
        key = table + draw(st.text(alphabet="abcdefghijklmnopqrstuvwxyz_.0123456789", min_size=1, max_size=12))
        value = draw(ANY_SCALAR)
    else:   # text as a user might type it after --set
        return draw(st.text(max_size=40))
    literal = _toml_literal(value)
    return f"{key}={literal if literal is not None else draw(st.text(max_size=10))}"


def _set_key(data: dict, key: str, value) -> None:
    node = data
    parts = key.split(".")
    for part in parts[:-1]:
        if isinstance(node, list):
            if not part.isdigit():
                return   # a name below a list (an earlier draw made a table a list): nothing to set
            idx = int(part)
            if idx >= len(node) or not isinstance(node[idx], (dict, list)):
                return   # past the end, or a scalar item (e.g. bodies = [true]): nothing to set below it
            node = node[idx]
        else:
            nxt = node.get(part)
            if not isinstance(nxt, (dict, list)):
                nxt = node[part] = {}
            node = nxt
    if isinstance(node, list):
        idx = int(parts[-1]) if parts[-1].isdigit() else None
        if idx is not None and idx < len(node):
            node[idx] = value
    else:
        node[parts[-1]] = value


def test_set_key_follows_tables_and_lists_and_never_raises() -> None:
    """The generator's own helper: a key reaches into tables and list items; a key that names a field below a
    list, runs past its end or below a scalar sets nothing (found by the slow run: an earlier draw had turned
    ``materials`` into a list, and ``materials.rubber.library`` raised ValueError in the test itself)."""
    data = {"materials": [], "bodies": [{"shape": {"r": 1}}, True]}
    _set_key(data, "materials.rubber.library", "x")
    _set_key(data, "bodies.0.shape.r", 2)
    _set_key(data, "bodies.1.shape", 3)
    _set_key(data, "bodies.5.shape", 3)
    _set_key(data, "bodies.0.name.first", "a")
    _set_key(data, "sph.kernel", "wendland")
    assert data == {"materials": [], "bodies": [{"shape": {"r": 2}, "name": {"first": "a"}}, True],
                    "sph": {"kernel": "wendland"}}


@st.composite
def scenario_bytes(draw) -> bytes:
    """A scenario file: the base with some keys set to generated values, perhaps with bytes spliced in."""
    import copy

    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 4))):
        if draw(st.booleans()):
            key, field = draw(st.sampled_from(LEAVES))
            value = draw(_field_value(field))
        else:
            key, value = draw(st.sampled_from(FREEFORM)), draw(ANY_VALUE)
        if _toml_literal(value) is not None:
            _set_key(data, key, value)
        if draw(st.integers(0, 9)) == 0:   # drop a table or key
            top = draw(st.sampled_from(sorted(data)))
            data.pop(top, None)
    try:
        raw = tomli_w.dumps(data).encode("utf-8")
    except (TypeError, ValueError):
        raw = tomli_w.dumps(BASE).encode("utf-8")
    mutation = draw(st.sampled_from(["none", "none", "none", "bytes", "cut"]))
    if mutation == "bytes":      # non-UTF-8 (or just odd) bytes somewhere
        at_ = draw(st.integers(0, len(raw)))
        raw = raw[:at_] + draw(st.binary(min_size=1, max_size=4).map(lambda b: b"\xff" + b)) + raw[at_:]
    elif mutation == "cut":      # a truncated file
        raw = raw[: draw(st.integers(0, len(raw)))]
    return raw


# ------------------------------------------------------------------------------------------- the property
def _check(capsys, path: Path, overrides: list[str]) -> None:
    argv = ["validate", str(path), "--max-particles", MAX_PARTICLES]
    for item in overrides:
        argv += ["--set", item]
    rc = cli.main(argv)          # anything but the CLI's one-line error escapes here and fails the test
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip() and not ln.startswith("[Taichi]")]
    COUNT["cases"] += 1
    if rc == 0:
        COUNT["valid"] += 1
        assert err[-1].endswith("bodies)"), err
        return
    COUNT["refused"] += 1
    assert rc == 2, (rc, err)
    assert len(err) == 1 and err[0].startswith("taisph: error:"), (overrides, err)
    assert "Traceback" not in err[0]


def _property(capsys, raw: bytes, overrides: list[str]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scenario.toml"
        path.write_bytes(raw)
        _check(capsys, path, overrides)


BASE_BYTES = tomli_w.dumps(BASE).encode("utf-8")
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
                derandomize=True, database=None)


@settings(max_examples=100, **SETTINGS)
@given(overrides=st.lists(override(), min_size=1, max_size=3))
def test_every_override_validates_or_fails_in_one_line(capsys, overrides) -> None:
    _property(capsys, BASE_BYTES, overrides)


@settings(max_examples=60, **SETTINGS)
@given(raw=scenario_bytes())
def test_every_scenario_file_validates_or_fails_in_one_line(capsys, raw) -> None:
    _property(capsys, raw, [])


_NAMES = st.sampled_from(["a", "b", "0", "1", "-1"])
_TOML_TREE = st.recursive(st.one_of(st.booleans(), st.integers(-3, 3), st.floats(allow_nan=False), st.text(max_size=3)),
                          lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                  st.dictionaries(_NAMES, inner, max_size=3)),
                          max_leaves=12)


@settings(max_examples=300, **SETTINGS)
@example(data={"impact": [False]}, keys=["impact.0.0"])
@example(data={"a": [True]}, keys=["a.0.b.1"])
@given(data=st.dictionaries(_NAMES, _TOML_TREE, max_size=4),
       keys=st.lists(st.lists(_NAMES, min_size=1, max_size=4).map(".".join), min_size=1, max_size=3))
def test_overrides_into_any_tables_and_lists_set_a_value_or_raise_config_error(data, keys) -> None:
    """``apply_overrides`` on any nesting of tables, lists and scalars: each ``key=value`` either sets the
    value where the key points or raises ConfigError (the CLI's one line), never another exception.  The slow
    run found ``impact.0.0=false`` with ``impact = [false]`` raising TypeError (a scalar list item)."""
    for key in keys:
        try:
            apply_overrides(data, [f"{key}=42"], "s.toml")
        except ConfigError as exc:
            assert exc.file == "s.toml" and exc.reason
            continue
        node = data
        for part in key.split("."):
            node = node[int(part)] if isinstance(node, list) else node[part]
        assert node == 42


@pytest.mark.slow
@settings(max_examples=1000, **{**SETTINGS, "derandomize": False})
@given(raw=scenario_bytes(), overrides=st.lists(override(), max_size=3))
def test_property_bigger_run(capsys, raw, overrides) -> None:
    _property(capsys, raw, overrides)


def test_the_property_ran_cases() -> None:
    """Runs after the two properties above (file order): they drew cases, some valid and some refused."""
    if COUNT["cases"] == 0:
        pytest.skip("the property tests did not run in this session")
    print(f"property cases: {COUNT}")
    assert COUNT["valid"] > 0 and COUNT["refused"] > 0, COUNT
    assert math.isfinite(COUNT["cases"])
