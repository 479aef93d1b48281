"""The points of a campaign: ``--vary key=v1,v2,...`` (a Cartesian product) or a grid file (one point a row).

A point is a list of ``--set``-style overrides of one base scenario, ``["impact.speed=3000",
"bodies.0.shape.radius=0.5"]``, and the name of its run directory, made from the same keys and values
(``impact.speed=3000__bodies.0.shape.radius=0.5``, characters other than letters, digits and ``.=+-_``
replaced by ``_``; a name longer than 120 characters, or one that two points share after that replacement,
ends in a hash of the overrides so that every point has its own directory).

:func:`validate_points` resolves every point's scenario (:func:`taisph.config.load_scenario`) before any run
starts: an unknown key, an empty value list, an unknown column of the grid file or a value the schema
refuses is one :class:`taisph.errors.ConfigError` naming the option or file, the key and the value.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path

from taisph.config import Scenario, load_scenario
from taisph.errors import ConfigError

MAX_NAME = 120
_UNSAFE = re.compile(r"[^A-Za-z0-9.=+\-_]")
#: the column separators a grid file's header may use (read_grid)
GRID_SEPARATORS = (",", ";", "\t")
_DECIMAL_COMMA = re.compile(r"^[+-]?\d+,\d+([eE][+-]?\d+)?$")


@dataclass
class Point:
    """One run of a campaign: the varied keys with their values (text, as given) and the run's name."""

    values: dict[str, str]
    name: str = ""
    origin: str = ""          # where it came from, for messages: "--vary" or "grid.csv row 3"
    scenario: Scenario | None = field(default=None, repr=False)

    @property
    def overrides(self) -> list[str]:
        return [f"{k}={v}" for k, v in self.values.items()]


def split_values(text: str) -> list[str]:
    """``"1,2,[3,4]"`` -> ``["1", "2", "[3,4]"]``: commas inside brackets or quotes do not split."""
    out, depth, quote, cur = [], 0, None, []
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def parse_vary(items: list[str]) -> dict[str, list[str]]:
    """``["impact.speed=3000,5000", ...]`` -> ``{"impact.speed": ["3000", "5000"], ...}`` (option syntax only)."""
    varied: dict[str, list[str]] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError("--vary", item, item, "must look like key.path=v1,v2,...")
        key, text = (s.strip() for s in item.split("=", 1))
        if not key or not all(key.split(".")):
            raise ConfigError("--vary", key, text, "the key must look like table.key (no empty parts)")
        if key in varied:
            raise ConfigError("--vary", key, text, "this key is varied twice; give all its values in one --vary")
        values = [v for v in split_values(text) if v != ""] if text else []
        if not values:
            raise ConfigError("--vary", key, text, "empty list of values (give key=v1,v2,...)")
        if len(set(values)) != len(values):
            raise ConfigError("--vary", key, text, "a value is repeated")
        varied[key] = values
    return varied


def product_points(varied: dict[str, list[str]]) -> list[Point]:
    """The Cartesian product of the varied keys' values, the first key varying slowest."""
    keys = list(varied)
    return [Point(dict(zip(keys, combo, strict=True)), origin="--vary")
            for combo in itertools.product(*(varied[k] for k in keys))]


def read_grid(path: str | Path) -> list[Point]:
    """One point per row of a CSV file whose header names scenario keys (``impact.speed,angle...``).

    As spreadsheets write it: UTF-8 with or without a byte-order mark (Excel's "CSV UTF-8"), LF or CRLF, and
    the separator the header uses, a comma, a semicolon (Excel where the decimal mark is a comma) or a tab.
    Blank lines and lines starting with ``#`` are skipped; errors name the file's own line numbers.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(str(path), "(file)", str(path), "no such grid file")
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(path), "(file)", str(path), f"cannot be read as UTF-8 text: {exc}") from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ConfigError(str(path), "(header)", "", "empty grid file: the first line names the keys")
    found = [d for d in GRID_SEPARATORS if d in lines[0][1]]
    if len(found) > 1:
        raise ConfigError(str(path), f"line {lines[0][0]}", lines[0][1], "the header mixes separators "
                          f"({' and '.join(map(repr, found))}): separate the keys with one of them")
    sep = found[0] if found else ","
    rows = [(n, next(csv.reader([line], delimiter=sep))) for n, line in lines]
    header = [h.strip() for h in rows[0][1]]
    for h in header:
        if not h or not all(h.split(".")):
            raise ConfigError(str(path), "(header)", h, "a column must name a scenario key such as impact.speed")
    if len(set(header)) != len(header):
        raise ConfigError(str(path), "(header)", sep.join(header), "a column is repeated")
    if len(rows) < 2:
        raise ConfigError(str(path), "(rows)", "", "the grid file has a header and no rows")
    points = []
    for n, row in rows[1:]:
        if len(row) != len(header):
            raise ConfigError(str(path), f"line {n}", sep.join(row),
                              f"has {len(row)} values for {len(header)} columns")
        values = {k: v.strip() for k, v in zip(header, row, strict=True)}
        for k, v in values.items():
            if v == "":
                raise ConfigError(str(path), f"{k} (line {n})", v, "empty value")
            if sep != "," and _DECIMAL_COMMA.match(v):
                raise ConfigError(str(path), f"{k} (line {n})", v, "a decimal comma: write the number with a "
                                  f"point ({v.replace(',', '.')})")
        points.append(Point(values, origin=f"{path} line {n}"))
    return points


def _safe(text: str) -> str:
    return _UNSAFE.sub("_", text)


def name_points(points: list[Point]) -> list[Point]:
    """Give every point its run-directory name (module doc), unique within the campaign."""
    names: dict[str, int] = {}
    for p in points:
        names[_safe("__".join(p.overrides))] = names.get(_safe("__".join(p.overrides)), 0) + 1
    for p in points:
        base = _safe("__".join(p.overrides)) or "base"
        if len(base) > MAX_NAME or names.get(base, 0) > 1:
            digest = hashlib.sha256("\n".join(p.overrides).encode()).hexdigest()[:10]
            base = f"{base[:MAX_NAME - 11]}-{digest}"
        p.name = base
    if len({p.name for p in points}) != len(points):
        dup = next(p for p in points if sum(q.name == p.name for q in points) > 1)
        raise ConfigError(dup.origin, "(point)", dup.overrides, "the same point is given twice")
    return points


def _overlaps(a: str, b: str) -> bool:
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def _refuse_set_on_varied_keys(base_overrides: list[str], points: list[Point]) -> None:
    """A ``--set`` on a key that a point also sets would be replaced by the point's value without a word:
    refuse it (the same key, or a table above or below it)."""
    for item in base_overrides:
        key, _, value = item.partition("=")
        key = key.strip()
        for p in points:
            varied = next((k for k in p.values if _overlaps(k, key)), None)
            if varied is not None:
                raise ConfigError("--set", key, value.strip(),
                                  f"{varied} is also varied (by {p.origin or 'the points'}), whose values would "
                                  "replace this one: drop the --set or the varied key")


def validate_points(scenario_path: str | Path, points: list[Point], base_overrides: list[str] | None = None) -> None:
    """Resolve every point's scenario; the first refused key or value is a :class:`ConfigError` that names
    where the point came from (``--vary`` or the grid file and line), the key and the value."""
    base_overrides = list(base_overrides or [])
    load_scenario(scenario_path, base_overrides)          # the base itself (its own file, key, value)
    _refuse_set_on_varied_keys(base_overrides, points)
    for p in points:
        try:
            p.scenario = load_scenario(scenario_path, base_overrides + p.overrides)
        except ConfigError as exc:
            varied = next((k for k in p.values if exc.key == k or exc.key.startswith(k + ".")
                           or k.startswith(exc.key + ".")), None)
            if varied is None:
                raise
            raise ConfigError(p.origin, exc.key, p.values[varied] if varied == exc.key else exc.value,
                              f"{exc.reason} (scenario {scenario_path})") from None


__all__ = ["Point", "name_points", "parse_vary", "product_points", "read_grid", "split_values", "validate_points"]
