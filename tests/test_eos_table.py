"""Tabulated EOS (taisph.sph.eos_table): exactness for a bilinear p, second-order convergence for a
smooth one, the continuation outside the table, a whole run against the analytic EOS, and bad tables."""

from pathlib import Path

import h5py
import numpy as np
import pytest

from taisph.config import load_scenario
from taisph.errors import ConfigError
from taisph.materials import build_param_table, load_material
from taisph.materials.evaluate import evaluate_eos, evaluate_eos_derivatives, tabulate_material
from taisph.simulation import Simulation
from taisph.sph import matparams as M
from taisph.sph.eos_table import _bilinear_np, read_table, write_table

from .helpers import scenario


def _tabulated(material, path, rho, u, with_cs=True):
    tabulate_material(material, rho, u, path, with_cs=with_cs)
    return material.replace({"eos": "tabulated", "eos_table": str(path)})


@pytest.mark.parametrize("with_cs", [True, False])
def test_ideal_gas_table_is_exact_on_any_grid(tmp_path, rng, with_cs):
    """p = (γ − 1)ρu is bilinear in (ρ, u): the interpolant reproduces p, both partials and
    c² = γ(γ − 1)u to round-off, also on a logarithmic grid and between its nodes."""
    gas = load_material("ideal_gas")
    tab = _tabulated(gas, tmp_path / "gas.h5", np.geomspace(1e-3, 10.0, 23), np.geomspace(1e-3, 100.0, 31),
                     with_cs)
    rho = np.exp(rng.uniform(np.log(1e-3), np.log(10.0), 500))
    u = np.exp(rng.uniform(np.log(1e-3), np.log(100.0), 500))
    for got, want in zip(evaluate_eos_derivatives(rho, u, tab), evaluate_eos_derivatives(rho, u, gas), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-13)
    # with a cs column the sound speed is interpolated (linear in u between nodes): not exact for √u,
    # within the interpolation error of the grid; without one it follows from the exact partials
    c_tab, c_gas = evaluate_eos(rho, u, tab)[1], evaluate_eos(rho, u, gas)[1]
    np.testing.assert_allclose(c_tab, c_gas, rtol=2e-2 if with_cs else 1e-13)


def test_tillotson_table_converges_at_second_order(tmp_path, rng):
    """In the compressed region (ρ ≥ ρ₀, smooth) the interpolation error of basalt's Tillotson p falls
    by ~4 per halving of the grid spacing; at 2 × 65 × 65 nodes it is below 1e-4 of the pressure scale."""
    basalt = load_material("basalt")
    rho0 = basalt.rho0
    rho = rng.uniform(rho0, 2.0 * rho0, 2000)
    u = rng.uniform(0.0, 5e6, 2000)
    p_exact = evaluate_eos_derivatives(rho, u, basalt)[0]
    errors = []
    for n in (17, 33, 65):
        tab = _tabulated(basalt, tmp_path / f"b{n}.h5", np.linspace(rho0, 2.0 * rho0, n),
                         np.linspace(0.0, 5e6, n), with_cs=False)
        errors.append(np.max(np.abs(evaluate_eos_derivatives(rho, u, tab)[0] - p_exact)))
    scale = np.max(np.abs(p_exact))
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(3.5 < r < 4.5 for r in ratios), (errors, ratios)
    assert errors[-1] / scale < 1e-4, errors


def test_kernel_equals_python_interpolant_inside_and_outside(tmp_path, rng):
    """The Taichi interpolant equals the numpy one everywhere, including the continuation outside the
    table: constant below the lowest ρ and u, linear above the highest."""
    rho_ax = np.array([1.0, 2.0, 4.0, 8.0])
    u_ax = np.array([0.0, 1.0, 3.0])
    p = rng.uniform(0.0, 10.0, (4, 3))
    path = write_table(tmp_path / "t.h5", rho_ax, u_ax, p)
    table = read_table(path)
    mat = load_material("basalt", {"eos": "tabulated", "eos_table": str(path), "has_strength": False,
                                   "bulk_modulus": 1.0, "p_min": -np.inf, "cs_min": 0.0})
    rho = rng.uniform(0.2, 12.0, 300)
    u = rng.uniform(-1.0, 5.0, 300)
    got = evaluate_eos_derivatives(rho, u, mat)
    want = np.array([_bilinear_np(table, r, e) for r, e in zip(rho, u, strict=True)]).T
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12)
    # nodes are reproduced exactly; below the table p is the edge value
    pn = evaluate_eos_derivatives(np.repeat(rho_ax, 3), np.tile(u_ax, 4), mat)[0]
    np.testing.assert_allclose(pn, p.ravel(), rtol=1e-14)
    assert evaluate_eos_derivatives(0.5, -2.0, mat)[0] == pytest.approx(p[0, 0], rel=1e-14)


@pytest.mark.parametrize("axis, expected", [
    (np.linspace(0.5, 9.5, 10), "uniform"),
    (np.geomspace(0.5, 9.5, 10), "log"),
    (np.array([0.5, 0.6, 1.0, 1.1, 2.0, 4.5, 4.6, 7.0, 9.0, 9.5]), "general"),
])
def test_cell_lookup_for_every_axis_spacing(tmp_path, rng, axis, expected):
    """The O(1) lookups of uniform and logarithmic axes and the bisection of any other find the same
    cells as numpy's searchsorted, at random points, on the nodes themselves and outside the table."""
    from taisph.sph.eos_table import SPACING_GENERAL, SPACING_LOG, SPACING_UNIFORM, axis_spacing

    kinds = {"uniform": SPACING_UNIFORM, "log": SPACING_LOG, "general": SPACING_GENERAL}
    assert axis_spacing(axis)[0] == kinds[expected]
    u_ax = np.linspace(0.0, 2.0, 5)
    p = rng.uniform(0.0, 10.0, (axis.size, u_ax.size))
    path = write_table(tmp_path / "t.h5", axis, u_ax, p)
    table = read_table(path)
    mat = load_material("basalt", {"eos": "tabulated", "eos_table": str(path), "has_strength": False,
                                   "bulk_modulus": 1.0, "p_min": -np.inf, "cs_min": 0.0})
    rho = np.concatenate([rng.uniform(0.0, 11.0, 400), axis, axis * (1 + 1e-15), axis * (1 - 1e-15)])
    u = rng.uniform(-0.5, 2.5, rho.size)
    got = evaluate_eos_derivatives(rho, u, mat)
    want = np.array([_bilinear_np(table, r, e) for r, e in zip(rho, u, strict=True)]).T
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-11, atol=1e-11)


def test_param_table_rows_carry_the_table(tmp_path):
    gas = load_material("ideal_gas")
    tab = _tabulated(gas, tmp_path / "gas.h5", np.linspace(0.1, 1.0, 5), np.linspace(0.1, 1.0, 4))
    t = build_param_table([gas, tab])
    packed = read_table(tab.eos_table).packed()
    assert t.shape == (2, M.N_PARAMS + packed.size)
    np.testing.assert_array_equal(t[1, M.TAB_START:], packed)
    assert not t[0, M.TAB_START:].any()
    assert packed[:3].tolist() == [5, 4, 1]
    assert packed[3] == 1 and packed[4] == pytest.approx(0.225) and packed[5] == 1   # uniform axes


def _sod_text(tabulated: bool) -> str:
    text = Path(scenario("sod")).read_text()
    text = text.replace("pressure = 1.0", "u = 2.5").replace("pressure = 0.1", "u = 2.0")
    if tabulated:   # a relative path: resolved against the scenario file's directory
        text += '\n[materials.ideal_gas]\neos = "tabulated"\neos_table = "tables/gas.h5"\n'
    return text


def test_sod_with_a_tabulated_ideal_gas_equals_the_analytic_run(tmp_path):
    """A whole run (summation density, viscosity, adaptive steps) with the ideal gas as a table gives
    the analytic EOS's result to round-off: the table enters every place the EOS does."""
    (tmp_path / "tables").mkdir()
    tabulate_material(load_material("ideal_gas"), np.geomspace(1e-3, 10.0, 30), np.geomspace(0.05, 50.0, 30),
                      tmp_path / "tables" / "gas.h5", with_cs=False)
    sims = {}
    for tabulated in (False, True):
        f = tmp_path / f"sod_{tabulated}.toml"
        f.write_text(_sod_text(tabulated))
        sim = Simulation.from_file(str(f), overrides=["setup.spacing=0.01"])
        sim.advance_to(0.1)
        sims[tabulated] = sim
    assert sims[True].materials[0].eos == "tabulated"
    assert sims[True].materials[0].eos_table == str((tmp_path / "tables" / "gas.h5").resolve())
    a, b = sims[False].arrays(), sims[True].arrays()
    assert sims[False].step_count == sims[True].step_count
    for key in ("x", "v", "rho", "e", "p", "soundspeed"):
        np.testing.assert_allclose(b[key], a[key], rtol=1e-10, atol=1e-12, err_msg=key)


def test_relative_table_path_is_stored_absolute_in_the_resolved_scenario(tmp_path):
    from taisph.config import scenario_to_toml

    (tmp_path / "tables").mkdir()
    tabulate_material(load_material("ideal_gas"), np.linspace(0.1, 2, 4), np.linspace(0.1, 5, 4),
                      tmp_path / "tables" / "gas.h5")
    f = tmp_path / "s.toml"
    f.write_text(_sod_text(True))
    text = scenario_to_toml(load_scenario(f))
    assert str((tmp_path / "tables" / "gas.h5").resolve()) in text


def _bad(tmp_path, **datasets):
    """A table file of ``datasets`` (a value of None: a group of that name instead of a dataset)."""
    path = tmp_path / "bad.h5"
    with h5py.File(path, "w") as f:
        for k, v in datasets.items():
            if v is None:
                f.create_group(k)
            else:
                f[k] = v
    return path


@pytest.mark.parametrize("datasets, fragment", [
    ({"rho": [1.0, 2.0], "u": [0.0, 1.0]}, "lacks dataset(s) p"),
    ({"rho": [2.0, 1.0], "u": [0.0, 1.0], "p": np.zeros((2, 2))}, "strictly increasing"),
    ({"rho": [1.0], "u": [0.0, 1.0], "p": np.zeros((1, 2))}, "at least 2 values"),
    ({"rho": [1.0, 2.0], "u": [0.0, 1.0], "p": np.zeros((2, 3))}, "expected (len(rho), len(u))"),
    ({"rho": [1.0, 2.0], "u": [0.0, 1.0], "p": [[0.0, np.nan], [1.0, 2.0]]}, "not finite at rho = 1"),
    ({"rho": [1.0, 2.0], "u": [0.0, 1.0], "p": np.zeros((2, 2)), "cs": -np.ones((2, 2))}, "negative"),
    # found by a structural fuzz of a tabulated basalt (a scratch script: 1,800 tables, datasets deleted,
    # reshaped, retyped, cut, given NaN or huge values): a traceback or a numpy warning before
    ({"rho": [1.0, 2.0], "u": [0.0, 1.0], "p": np.zeros((2, 2)), "cs": None}, "cs is not a dataset"),
    ({"rho": [1.0, 2.0], "u": [0.0, 1.0], "p": np.zeros((2, 2), np.complex64)}, "complex64 values, not real"),
    ({"rho": np.array([b"1", b"2"]), "u": [0.0, 1.0], "p": np.zeros((2, 2))}, "|S1 values, not real"),
    ({"rho": [1.0, 2.0], "u": [0.0, 1.0], "p": [[0.0, 1e308], [1.0, 2.0]]}, "beyond ±1e+50 at rho = 1"),
    ({"rho": [0.0, 1e-300], "u": [0.0, 1.0], "p": np.zeros((2, 2))}, "steps >= 1e-50"),
])
def test_bad_table_names_key_and_file(tmp_path, datasets, fragment):
    path = _bad(tmp_path, **datasets)
    with pytest.raises(ConfigError) as exc:
        load_material("basalt", {"eos": "tabulated", "eos_table": str(path)}, source="scenario.toml")
    e = exc.value
    assert e.key == "materials.basalt.eos_table" and e.file == "scenario.toml" and str(path) in str(e)
    assert fragment in e.reason


def test_missing_table_file_or_key(tmp_path):
    with pytest.raises(ConfigError, match="no such table file"):
        load_material("basalt", {"eos": "tabulated", "eos_table": str(tmp_path / "none.h5")}, source="s.toml")
    (tmp_path / "junk.h5").write_text("not hdf5")
    with pytest.raises(ConfigError, match="not a readable HDF5 file"):
        load_material("basalt", {"eos": "tabulated", "eos_table": str(tmp_path / "junk.h5")}, source="s.toml")
    with pytest.raises(ConfigError) as exc:
        load_material("basalt", {"eos": "tabulated"}, source="s.toml")
    assert exc.value.key == "materials.basalt.eos_table" and "required" in exc.value.reason


def test_resume_uses_and_checks_the_same_table(tmp_path):
    """A stopped tabulated run resumes from its run directory (the table path is absolute there) and
    refuses to continue with a table that changed since it started."""
    from taisph.errors import RunDirError
    from taisph.run import Runner

    (tmp_path / "tables").mkdir()
    table = tmp_path / "tables" / "gas.h5"
    gas = load_material("ideal_gas")
    tabulate_material(gas, np.geomspace(1e-3, 10.0, 12), np.geomspace(0.05, 50.0, 12), table, with_cs=False)
    f = tmp_path / "sod.toml"
    f.write_text(_sod_text(True))
    overrides = ["setup.spacing=0.02", "simulation.output_interval=0.01"]
    Runner.fresh(f, tmp_path / "run", overrides + ["simulation.end_time=0.02"]).run(progress=False)
    resumed = Runner.resume(tmp_path / "run", ["simulation.end_time=0.03"])
    assert resumed.run(progress=False).t_end == pytest.approx(0.03)
    tabulate_material(gas, np.geomspace(1e-3, 10.0, 13), np.geomspace(0.05, 50.0, 12), table, with_cs=False)
    with pytest.raises(RunDirError, match="not the one the run started with"):
        Runner.resume(tmp_path / "run", ["simulation.end_time=0.04"])


def test_resample_rho_T_onto_rho_u(tmp_path, rng):
    """An ideal gas given on a (ρ, T) grid with u = c_v T: resampled to (ρ, u) it is exact (p is linear
    in u along each row), and the table then equals the analytic EOS; a u range outside a row is refused."""
    from taisph.sph.eos_table import resample_rho_T

    gas = load_material("ideal_gas")
    rho = np.geomspace(0.01, 10.0, 15)
    T = np.geomspace(10.0, 1e4, 40)
    c_v = 0.3
    u_rt = np.broadcast_to(c_v * T, (rho.size, T.size))
    p_rt = (gas.gamma - 1.0) * rho[:, None] * u_rt
    cs_rt = np.sqrt(gas.gamma * (gas.gamma - 1.0) * u_rt)
    u_axis = np.linspace(3.0, 3000.0, 50)
    p, cs = resample_rho_T(rho, T, p_rt, u_rt, u_axis, cs_rt)
    np.testing.assert_allclose(p, (gas.gamma - 1.0) * rho[:, None] * u_axis[None, :], rtol=1e-13)
    assert cs.shape == p.shape
    path = write_table(tmp_path / "gas.h5", rho, u_axis, p)
    tab = gas.replace({"eos": "tabulated", "eos_table": str(path)})
    r, e = rng.uniform(0.01, 10.0, 200), rng.uniform(3.0, 3000.0, 200)
    np.testing.assert_allclose(evaluate_eos(r, e, tab)[0], evaluate_eos(r, e, gas)[0], rtol=1e-12)
    with pytest.raises(ValueError, match="covers u in"):
        resample_rho_T(rho, T, p_rt, u_rt, np.linspace(1.0, 3000.0, 5))
    with pytest.raises(ValueError, match="does not increase"):
        resample_rho_T(rho, T, p_rt, u_rt[:, ::-1], u_axis)


def test_porous_material_on_a_tabulated_matrix_eos(tmp_path, rng):
    """The p–α model evaluates the matrix EOS at αρ: with the matrix as a fine table the porous pressure
    and sound speed follow the analytic ones to the table's interpolation error (the cs column of the
    table is the solid's; the porous sound speed interpolation of the model sits on top of it)."""
    from taisph.materials.evaluate import evaluate_porous_eos

    porous = load_material("porous_basalt")
    rho_s = np.linspace(0.8, 1.6, 161) * porous.rho0
    tab = _tabulated(porous, tmp_path / "matrix.h5", rho_s, np.linspace(0.0, 4e6, 81))
    alpha = rng.uniform(1.0, porous.alpha0, 300)
    rho = rng.uniform(0.9, 1.4, 300) * porous.rho0 / alpha
    u = rng.uniform(0.0, 3.5e6, 300)
    p_a, c_a = evaluate_porous_eos(rho, u, alpha, porous)
    p_t, c_t = evaluate_porous_eos(rho, u, alpha, tab)
    # measured: 4e-6 of the largest pressure, 9e-5 in c (161 x 81 nodes); bounds 10x that
    np.testing.assert_allclose(p_t, p_a, rtol=0, atol=4e-5 * np.abs(p_a).max())
    np.testing.assert_allclose(c_t, c_a, rtol=1e-3)


def test_a_portable_copy_of_a_scenario_means_the_same_elsewhere(tmp_path):
    """A sweep keeps its scenario as config.loader.portable_scenario_text writes it: stored in another folder,
    its relative table path still names the same table (a verbatim copy would look for DIR/tables/gas.h5)."""
    from taisph.config.loader import portable_scenario_text

    (tmp_path / "tables").mkdir()
    tabulate_material(load_material("ideal_gas"), np.linspace(0.1, 2, 4), np.linspace(0.1, 5, 4),
                      tmp_path / "tables" / "gas.h5")
    f = tmp_path / "s.toml"
    f.write_text(_sod_text(True))
    text = portable_scenario_text(f)
    assert text == portable_scenario_text(f)   # the same bytes, the same SHA-256, every time
    (tmp_path / "elsewhere").mkdir()
    copy = tmp_path / "elsewhere" / "scenario.toml"
    copy.write_text(text)
    assert load_scenario(copy) == load_scenario(f)
    verbatim = tmp_path / "elsewhere" / "verbatim.toml"
    verbatim.write_text(f.read_text())
    assert load_scenario(verbatim) != load_scenario(f)
