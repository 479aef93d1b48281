"""Real EOS tables (taisph.materials.tables): WoMa's (ρ, T) tables converted to (ρ, u), cached.

Round trips (ρ, T) → (ρ, u) → p, c at the source nodes and at the centres of the source cells, monotone
T(u) rows, the cache (rebuilt when the source changes), the library materials, and the one-line error
without WoMa.  The SESAME tables (≈ 0.15 MB) run by default; ANEOS and AQUA (28–41 MB of text) are slow.
"""

from __future__ import annotations

import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from taisph import cli
from taisph.errors import ConfigError, ExtraMissingError
from taisph.materials import load_material, material_table, table_materials
from taisph.materials import tables as tb
from taisph.materials.evaluate import evaluate_eos, evaluate_eos_derivatives
from taisph.sph.eos_table import read_table, resample_rho_T

from .helpers import scenario

# bounds on the error |Δp|/max(|p|, 1 bar) and |Δc|/c over the condensed or hot nodes (p ≥ 1 bar or
# T ≥ 1000 K), from the measured values (closing note of issue 12) with a margin of ≈ 1.5-2:
# (median, 95th percentile) at the source nodes, and at the centres of the source cells
P_GRID, P_OFF, C_GRID = (1e-3, 0.02), (4e-3, 0.09), (1e-3, 0.06)

SESAME = ["SESAME_basalt_7530.txt", "SESAME_iron_2140.txt", "SESAME_water_7154.txt"]
BIG = ["ANEOS_forsterite_S19.txt", "ANEOS_iron_S20.txt", "ANEOS_Fe85Si15_S20.txt", "AQUA_H20.txt"]
TABLES = SESAME + [pytest.param(n, marks=pytest.mark.slow) for n in BIG]


# ------------------------------------------------------------------------------------ synthetic table
def _write_source(path: Path, rho: np.ndarray, T: np.ndarray, scale: float = 1.0) -> None:
    """A SESAME-style file of a stiffened hot gas: u = c_v T + e_c(ρ), p = (γ−1) ρ c_v T + K(ρ/ρ₀ − 1);
    p is linear in u at fixed ρ, so the (ρ, u) table must reproduce it to round-off on the ρ nodes."""
    cv, gamma, rho0, K = 1000.0, 1.5, 3000.0, 1e10 * scale
    R, TT = np.meshgrid(rho, T, indexing="ij")
    u = cv * TT + 1e3 * (R / rho0) ** 2
    p = (gamma - 1) * R * cv * TT + K * (R / rho0 - 1)
    c = np.sqrt(np.maximum(K / rho0 + gamma * (gamma - 1) * cv * TT, 1.0))
    lines = ["# synthetic"] * 12 + ["20260101", f"{rho.size} {T.size}", " ".join(f"{x:.17g}" for x in rho),
                                    " ".join(f"{x:.17g}" for x in T)]
    for j in range(T.size):
        for i in range(rho.size):
            lines.append(f"{u[i, j]:.17g} {p[i, j]:.17g} {c[i, j]:.17g} 0.0")
    path.write_text("\n".join(lines) + "\n")


def test_synthetic_round_trip_is_exact_on_density_nodes(tmp_path, monkeypatch):
    monkeypatch.setenv("TAISPH_CACHE", str(tmp_path / "cache"))
    src_path = tmp_path / "synthetic.txt"
    rho, T = np.geomspace(10.0, 1e4, 30), np.geomspace(10.0, 1e5, 25)
    _write_source(src_path, rho, T)
    src = tb.read_sesame_style(src_path)
    assert src.u.shape == (30, 25) and src.p[3, 4] == pytest.approx(0.5 * rho[3] * 1000 * T[4]
                                                                    + 1e10 * (rho[3] / 3000 - 1))
    out = tb.cached_table(str(src_path))
    tab = read_table(out)
    i, j = np.meshgrid(np.arange(30), np.arange(25), indexing="ij")
    p, c = tb.interpolate(tab, src.rho[i], src.u)
    # linear in u: exact, except in the cell that straddles a row's cold curve (clamped below it)
    k = np.clip(np.searchsorted(tab.u, src.u, side="right") - 1, 0, tab.u.size - 2)
    clean = tab.u[k] >= src.u[:, :1]
    assert clean.mean() > 0.85
    np.testing.assert_allclose(p[clean], src.p[clean], rtol=1e-9, atol=1e-9 * 1e10)
    np.testing.assert_allclose(c[clean], src.c[clean], rtol=0.02)   # c is not linear in u: 2 %
    with h5py.File(out) as f:
        assert f.attrs["source_sha256"] == src.sha256 and f.attrs["converter_version"] == tb.CONVERTER_VERSION
        T_conv = f["T"][()]
    assert np.all(np.diff(T_conv, axis=1) >= 0)


def test_cache_is_reused_and_rebuilt_when_the_source_changes(tmp_path, monkeypatch):
    monkeypatch.setenv("TAISPH_CACHE", str(tmp_path / "cache"))
    src_path = tmp_path / "synthetic.txt"
    rho, T = np.geomspace(10.0, 1e4, 12), np.geomspace(10.0, 1e5, 10)
    _write_source(src_path, rho, T)
    out = tb.cached_table(str(src_path))
    assert out.parent == tmp_path / "cache" / "eos"
    stamp = out.stat().st_mtime_ns
    assert tb.cached_table(str(src_path)) == out and out.stat().st_mtime_ns == stamp   # reused
    p_before = read_table(out).p.copy()
    _write_source(src_path, rho, T, scale=2.0)                                        # source changed
    assert tb.cached_table(str(src_path)) == out
    with h5py.File(out) as f:
        assert f.attrs["source_sha256"] == tb.file_sha256(src_path)
    assert not np.allclose(read_table(out).p, p_before)
    monkeypatch.setattr(tb, "CONVERTER_VERSION", "test-next")                         # converter changed
    tb.cached_table(str(src_path))
    with h5py.File(out) as f:
        assert f.attrs["converter_version"] == "test-next"
    assert not list(out.parent.glob(".*.tmp"))                                        # written atomically


@pytest.mark.parametrize("damage", ["flip", "truncate", "garbage"])
def test_a_damaged_cache_is_rebuilt_to_the_same_bytes(tmp_path, monkeypatch, damage):
    """The cached table is checked against the SHA-256 beside it before HDF5 opens it: a flipped byte
    (read back as other numbers, or a crash inside HDF5), a cut or a file of random bytes is rebuilt, to
    the bytes of the first build (which a run's checkpoint records)."""
    monkeypatch.setenv("TAISPH_CACHE", str(tmp_path / "cache"))
    src_path = tmp_path / "synthetic.txt"
    _write_source(src_path, np.geomspace(10.0, 1e4, 12), np.geomspace(10.0, 1e5, 10))
    out = tb.cached_table(str(src_path))
    good = out.read_bytes()
    assert (out.parent / (out.name + ".sha256")).read_text().strip() == tb.file_sha256(out)
    b = bytearray(good)
    if damage == "flip":
        b[len(b) // 2] ^= 0x20
    elif damage == "truncate":
        b = b[: len(b) // 3]
    else:
        b = bytearray(np.random.default_rng(3).integers(0, 256, len(b), dtype=np.uint8).tobytes())
    out.write_bytes(bytes(b))
    assert tb.cached_table(str(src_path)) == out
    assert out.read_bytes() == good


def test_nonmonotone_rows_drop_nodes_and_clamp():
    rho = np.array([1.0, 2.0])
    T = np.array([1.0, 2.0, 3.0, 4.0])
    u = np.array([[1.0, 1.0, 2.0, 3.0], [1.0, 2.0, 1.5, 4.0]])   # flat, then a dip
    p = np.array([[10.0, 11.0, 20.0, 30.0], [10.0, 20.0, 15.0, 40.0]])
    with pytest.raises(ValueError, match="does not increase"):
        resample_rho_T(rho, T, p, u, np.array([1.0, 2.0]))
    out, _ = resample_rho_T(rho, T, p, u, np.array([0.5, 1.0, 2.5, 5.0]), outside="extend", nonmonotone="drop")
    np.testing.assert_allclose(out[0], [10.0, 10.0, 25.0, 50.0])   # (1,11) dropped; cold clamped, hot linear
    np.testing.assert_allclose(out[1], [10.0, 10.0, 25.0, 50.0])   # (1.5, 15) dropped; hot slope 10


def test_bad_source_file_is_a_config_error(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("# x\n" * 12 + "1\n3 2\n1 2 3\n1 2\n1 2 3 4\n")
    with pytest.raises(ConfigError, match="3 x 2 nodes"):
        tb.read_sesame_style(bad)


# ---------------------------------------------------------------------------------- shipped tables
@pytest.mark.parametrize("name", TABLES)
def test_shipped_table_round_trip(name, table_cache):
    pytest.importorskip("woma")
    src = tb.read_sesame_style(tb.resolve_source("woma:" + name))
    out = tb.cached_table("woma:" + name)
    tab = read_table(out)
    err = tb.resampling_errors(src, out)
    assert err["grid_n"] > 1000 and err["offgrid_n"] > 1000
    assert err["grid_p_median"] < P_GRID[0] and err["grid_p_p95"] < P_GRID[1], err
    assert err["offgrid_p_median"] < P_OFF[0] and err["offgrid_p_p95"] < P_OFF[1], err
    if tab.cs is not None:
        assert err["grid_c_median"] < C_GRID[0] and err["grid_c_p95"] < C_GRID[1], err
    # monotone: T(ρ, u) never decreases with u on any row, and spans the source's range
    with h5py.File(out) as f:
        T = f["T"][()]
        dropped = int(f.attrs["dropped_nodes"])
    assert np.all(np.diff(T, axis=1) >= 0)
    assert dropped < 0.15 * src.u.size
    assert T.min() == pytest.approx(src.T.min()) and T.max() >= src.T.max()   # hot end continued


def test_library_material_on_a_table(table_cache):
    pytest.importorskip("woma")
    m = load_material("basalt_sesame")
    assert m.eos == "tabulated" and m.eos_source == "woma:SESAME_basalt_7530.txt"
    assert Path(m.eos_table).parent == table_cache / "eos"
    assert m.has_strength and m.shear_modulus() == 22.7e9 and m.p_min == -m.K   # BA99 strength: tension kept
    assert 3e10 < m.K < 2e11 and "298 K" in m.citations["bulk_modulus"]
    w = load_material("water_sesame")
    assert w.is_water and not w.has_strength and w.p_min == 0.0   # strengthless: no tension
    # the Taichi kernels (the run's code path) agree with the numpy interpolant at off-grid points
    tab = read_table(m.eos_table)
    rng = np.random.default_rng(3)
    rho = rng.uniform(1000.0, 6000.0, 200)
    u = np.exp(rng.uniform(np.log(1e4), np.log(1e8), 200))
    p_k, _, _ = evaluate_eos_derivatives(rho, u, m)
    p_np, _ = tb.interpolate(tab, rho, u)
    np.testing.assert_allclose(p_k, p_np, rtol=1e-12, atol=1e-6)
    p_cut, c = evaluate_eos(rho, u, w)
    assert np.all(p_cut >= 0.0) and np.all(c >= w.cs_min)   # cut-off and sound-speed floor


# ---------------------------------------------------------------------------------- without WoMa
def test_without_woma_a_scenario_says_so_in_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "woma", None)   # as if not installed
    monkeypatch.setenv("TAISPH_CACHE", str(tmp_path / "cache"))
    with pytest.raises(ExtraMissingError, match=r"taisph\[planets\]"):
        tb.woma_data_dir("forsterite_aneos")
    text = scenario("relaxed_body").read_text()
    path = tmp_path / "s.toml"
    path.write_text(text)
    material = next(line for line in text.splitlines() if line.startswith("material ="))
    path.write_text(text.replace(material, 'material = "forsterite_aneos"', 1))
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("taisph: error:")
    assert str(path) in err[0] and "forsterite_aneos" in err[0] and "taisph[planets]" in err[0]
    rows = {r["name"]: r for r in material_table(table_materials())}
    assert "needs WoMa" in rows["forsterite_aneos"]["table"] and rows["basalt_sesame"]["mu"] == 22.7e9
