"""Load a scenario file: TOML → dict → ``--set`` overrides → validated :class:`Scenario`.

Every error names the file, the key and the value, on one line (:class:`taisph.errors.ConfigError`).
"""

from __future__ import annotations

import codecs
import difflib
import math
import sys
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from taisph.config.schema import Scenario
from taisph.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file as a dict; a missing, unreadable, non-UTF-8 or malformed file is a :class:`ConfigError`.  A
    leading UTF-8 byte-order mark (Notepad's "UTF-8 with BOM"), which TOML itself does not allow, is skipped."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(str(path), "(file)", str(path), "is a directory, not a TOML file")
    if not path.is_file():
        raise ConfigError(str(path), "(file)", str(path), "no such file (it does not exist)")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(str(path), "(file)", str(path), f"cannot be read: {exc.strerror or exc}") from None
    bom = len(codecs.BOM_UTF8) if raw.startswith(codecs.BOM_UTF8) else 0   # as Windows editors save UTF-8
    try:
        text = raw[bom:].decode("utf-8")
    except UnicodeDecodeError as exc:
        at = bom + exc.start
        line = raw[:at].count(b"\n") + 1
        raise ConfigError(str(path), "(encoding)", raw[at: at + 1],
                          f"not UTF-8 text (byte {at}, line {line}); TOML files are UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), "(syntax)", "", f"not valid TOML: {exc}") from None


def parse_value(text: str) -> Any:
    """A ``--set`` value as TOML (numbers, booleans, strings, arrays); bare words are strings, except
    ``True``/``False`` in any case, which are booleans (the schema's types are strict)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if text.strip().lower() in ("true", "false"):
            return text.strip().lower() == "true"
        return text


def apply_overrides(data: dict[str, Any], overrides: list[str] | None, source: str | None = None) -> dict:
    """Apply ``key.path=value`` overrides (list indices as numbers: ``bodies.0.spacing=0.1``)."""
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(source, item, item, "an override must look like key.path=value")
        try:
            item.encode("utf-8")
        except UnicodeEncodeError:
            raise ConfigError(source, "--set", item.encode("utf-8", "surrogateescape"),
                              "not UTF-8 text") from None
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(parts):
            raise ConfigError(source, key, text, "an override key must look like table.key (no empty parts)")
        node: Any = data
        for depth, part in enumerate(parts[:-1]):
            here = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                node = node[_index(part, node, here, source)]
            else:
                node = node.setdefault(part, {})
            if not isinstance(node, (dict, list)):     # a scalar, in a table or as a list item
                raise ConfigError(source, here, node, "is not a table")
        last = parts[-1]
        if isinstance(node, list):
            node[_index(last, node, key, source)] = parse_value(text)
        else:
            node[last] = parse_value(text)
    return data


def _index(part: str, node: list, key: str, source: str | None) -> int:
    try:
        idx = int(part)
    except ValueError:
        raise ConfigError(source, key, part, "expected a list index") from None
    if not -len(node) <= idx < len(node):
        raise ConfigError(source, key, idx, f"index out of range (the list has {len(node)} entries)")
    return idx


def _known_keys(model: type[BaseModel] | None, loc: tuple) -> list[str]:
    """Field names of the model that holds the (unknown) key at ``loc`` (for a did-you-mean hint)."""
    node = model
    for part in loc[:-1]:
        if node is None or isinstance(part, int):
            continue
        field = node.model_fields.get(part)
        if field is None:
            return []
        ann = field.annotation
        node = None
        for cand in getattr(ann, "__args__", ()) + (ann,):
            if isinstance(cand, type) and issubclass(cand, BaseModel):
                node = cand
                break
            for sub in getattr(cand, "__args__", ()):
                if isinstance(sub, type) and issubclass(sub, BaseModel):
                    node = sub
    return list(node.model_fields) if node is not None else []


def _lookup(data: Any, loc: tuple) -> Any:
    node = data
    for part in loc:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def _check_finite(data: Any, path: str, source: str | None) -> None:
    if isinstance(data, float) and not math.isfinite(data):
        raise ConfigError(source, path, data, "must be a finite number")
    if isinstance(data, dict):
        for k, v in data.items():
            _check_finite(v, f"{path}.{k}" if path else str(k), source)
    elif isinstance(data, list):
        for i, v in enumerate(data):
            _check_finite(v, f"{path}.{i}", source)


def validate_scenario(data: dict[str, Any], source: str | None = None) -> Scenario:
    """Validate a scenario dict; the first problem becomes a one-line :class:`ConfigError`."""
    _check_finite(data, "", source)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors()
        # a misspelt key shows as "unknown key" and "missing": the unknown key is the useful message
        err = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
        loc = tuple(err["loc"])
        key = ".".join(str(p) for p in loc)
        msg = err["msg"]
        value = err.get("input")
        if msg.startswith("Value error, @"):
            _, k, v, reason = msg.split("@", 3)
            raise ConfigError(source, k, v, reason) from None
        if err["type"] == "extra_forbidden":
            known = _known_keys(Scenario, loc)
            hint = difflib.get_close_matches(str(loc[-1]), known, n=1)
            reason = "unknown key" + (f" (did you mean '{hint[0]}'?)" if hint else "")
            raise ConfigError(source, key, value, reason) from None
        if err["type"] == "missing":
            raise ConfigError(source, key, None, "required key is missing") from None
        value = _lookup(data, loc) if value is None else value
        msg = msg.removeprefix("Value error, ")
        raise ConfigError(source, key, value, msg[0].lower() + msg[1:]) from None


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read, override and validate a scenario file."""
    data = read_toml(path)
    apply_overrides(data, overrides, str(path))
    _absolute_table_paths(data, Path(path))
    return validate_scenario(data, str(path))


def _absolute_table_paths(data: dict, path: Path) -> None:
    """``materials.<name>.eos_table`` relative to the scenario file -> absolute, so that the copy of the
    scenario in the run directory (and ``--resume``) finds the same table."""
    materials = data.get("materials")
    if not isinstance(materials, dict):
        return
    for entry in materials.values():
        if isinstance(entry, dict) and isinstance(entry.get("eos_table"), str) and entry["eos_table"]:
            entry["eos_table"] = str((path.parent / Path(entry["eos_table"]).expanduser()).resolve())


def portable_scenario_text(path: str | Path) -> str:
    """The scenario file ``path`` as TOML text that means the same wherever it is stored: its tables' paths
    (``materials.<name>.eos_table``, relative to the file) made absolute, nothing else resolved or filled in
    (comments dropped).  A sweep keeps its scenario this way (:mod:`taisph.campaign.sweep`)."""
    import tomli_w

    data = read_toml(path)
    _absolute_table_paths(data, Path(path))
    return tomli_w.dumps(data)


def scenario_to_toml(scenario: Scenario) -> str:
    """The resolved scenario (all defaults filled in) as TOML text."""
    import tomli_w

    data = scenario.model_dump(mode="json", exclude_none=True)
    return tomli_w.dumps(data)
