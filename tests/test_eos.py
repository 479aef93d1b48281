"""Equations of state: Tillotson against an independent numpy evaluation of the published formulas,
finite-difference checks of the sound speed, continuity, Murnaghan / ideal gas / isothermal, cut-offs."""

from __future__ import annotations

import numpy as np
import pytest

from taisph.materials import load_material, material_from_dict
from taisph.materials.evaluate import evaluate_eos, evaluate_eos_derivatives

# ---------------------------------------------------------------------------------------------------
# Independent reference: Tillotson (1962) as written in Melosh (1989, App. II) / Benz & Asphaug (1999),
# vectorised and complex-safe, so the partial derivatives come from the complex-step method
# (f'(x) = Im f(x + i h)/h, no subtractive cancellation: exact to rounding for h = 1e-30 x) and no
# hand-derived derivative is shared with the code under test.
# ---------------------------------------------------------------------------------------------------


def tillotson_reference(rho, u, m):
    rho0, A, B = m.rho0, m.till_A, m.till_B
    E0, Eiv, Ecv = m.till_E0, m.till_Eiv, m.till_Ecv
    a, b, alpha, beta = m.till_a, m.till_b, m.till_alpha, m.till_beta
    eta = rho / rho0
    mu = eta - 1.0
    omega = u / (E0 * eta**2) + 1.0
    p_c = (a + b / omega) * rho * u + A * mu + B * mu**2
    x = rho0 / rho - 1.0
    p_e = a * rho * u + (b * rho * u / omega + A * mu * np.exp(-beta * x)) * np.exp(-alpha * x**2)
    p_mid = ((Ecv - u) * p_c + (u - Eiv) * p_e) / (Ecv - Eiv)
    compressed_or_cold = (np.real(rho) >= rho0) | (np.real(u) <= Eiv)
    hot = ~compressed_or_cold & (np.real(u) >= Ecv)
    return np.where(compressed_or_cold, p_c, np.where(hot, p_e, p_mid))


def reference_state(rho, u, m):
    """p, dp/drho|_u, dp/du|_rho, c^2 = dp/drho + p/rho^2 dp/du from the independent formula."""
    h_rho = 1e-30 * rho
    h_u = 1e-30 * np.maximum(u, m.till_Eiv)
    p = tillotson_reference(rho, u, m)
    dpdrho = np.imag(tillotson_reference(rho + 1j * h_rho, u + 0j, m)) / h_rho
    dpdu = np.imag(tillotson_reference(rho + 0j, u + 1j * h_u, m)) / h_u
    return p, dpdrho, dpdu, dpdrho + p / rho**2 * dpdu


def region(rho, u, m):
    """0 compressed (rho >= rho0), 1 cold expanded, 2 intermediate, 3 expanded hot."""
    r = np.full(np.shape(rho), 2)
    r[(rho < m.rho0) & (u <= m.till_Eiv)] = 1
    r[(rho < m.rho0) & (u >= m.till_Ecv)] = 3
    r[rho >= m.rho0] = 0
    return r


def raw(name):
    """Library material without cut-offs, so the bare formula is tested."""
    return load_material(name, {"p_min": -np.inf, "cs_min": 0.0}, source="test")


def state_grid(m):
    eta = np.array([0.15, 0.3, 0.45, 0.6, 0.75, 0.9, 0.97, 0.999, 1.0, 1.001, 1.05, 1.3, 2.0, 3.5])
    uf = np.array([0.0, 0.02, 0.5, 0.999, 1.0])  # fractions of u_iv
    between = np.array([0.1, 0.5, 0.9])  # fractions of the way from u_iv to u_cv
    u = np.concatenate([uf * m.till_Eiv, m.till_Eiv + between * (m.till_Ecv - m.till_Eiv),
                        m.till_Ecv * np.array([1.0, 1.001, 2.0, 10.0, 100.0])])
    R, U = np.meshgrid(eta * m.rho0, u, indexing="ij")
    return R.ravel(), U.ravel()


def pressure_scale(rho, u, m):
    """Sum of the magnitudes of the terms of p: rounding in any of them is at most a few ulp of this."""
    mu = rho / m.rho0 - 1.0
    return m.till_A * np.abs(mu) + m.till_B * mu**2 + (abs(m.till_a) + abs(m.till_b)) * rho * u + 1.0


@pytest.mark.parametrize("name", ["basalt", "ice", "dunite"])
def test_tillotson_pressure_against_reference(name):
    m = raw(name)
    rho, u = state_grid(m)
    reg = region(rho, u, m)
    assert all(np.count_nonzero(reg == k) >= 10 for k in range(4)), "grid must cover every branch"
    p, cs = evaluate_eos(rho, u, m)
    p_ref, _, _, c2_ref = reference_state(rho, u, m)
    # same formula evaluated in a different order: differences are a few ulp (2.2e-16) of the largest
    # term; 1e-12 leaves a factor ~1e3 and would still catch any wrong coefficient or branch
    scale = pressure_scale(rho, u, m)
    np.testing.assert_array_less(np.abs(p - p_ref), 1e-12 * scale)
    # sound speed: c^2 against the complex-step c^2 of the reference (floored at 0 since cs_min = 0);
    # terms of c^2 are at most ~ (A + 2B|mu|)/rho0 + |p|/rho^2 * (dp/du) + ...; same 1e-12 argument
    c2_scale = (m.till_A + 2 * m.till_B * np.abs(rho / m.rho0 - 1)) / m.rho0 + np.abs(c2_ref) \
        + (m.till_a + 3 * m.till_b) * u + scale / rho
    np.testing.assert_array_less(np.abs(cs**2 - np.maximum(c2_ref, 0.0)), 1e-11 * c2_scale)


@pytest.mark.parametrize("name", ["basalt", "ice", "dunite"])
def test_tillotson_partial_derivatives_against_reference(name):
    m = raw(name)
    rho, u = state_grid(m)
    p, dpdrho, dpdu = evaluate_eos_derivatives(rho, u, m)
    p_ref, dr_ref, du_ref, _ = reference_state(rho, u, m)
    scale = pressure_scale(rho, u, m)
    # d/drho terms are ~ scale/rho times (1 + 2 alpha x rho0/rho + beta rho0/rho): bound generously
    x = m.rho0 / rho - 1
    dr_scale = scale / rho * (1 + 2 * m.till_alpha * np.abs(x) * m.rho0 / rho + m.till_beta * m.rho0 / rho)
    np.testing.assert_array_less(np.abs(dpdrho - dr_ref), 1e-12 * dr_scale + 1e-12 * m.till_A / m.rho0)
    du_scale = (abs(m.till_a) + abs(m.till_b)) * rho + scale / (m.till_Ecv - m.till_Eiv)
    np.testing.assert_array_less(np.abs(dpdu - du_ref), 1e-12 * du_scale)


@pytest.mark.parametrize("name", ["basalt", "ice", "dunite"])
def test_tillotson_sound_speed_finite_differences(name):
    """c^2 = dp/drho|_u + p/rho^2 dp/du|_rho with central differences of the kernel's own p."""
    m = raw(name)
    rho, u = state_grid(m)
    # keep points whose FD stencil stays inside one branch and at u > 0 (u < 0 is evaluated as u = 0),
    # and where c^2 > 0 (no floor)
    eps = 1e-5
    away = (np.abs(rho / m.rho0 - 1) > 10 * eps) & (u > 0) \
        & (np.abs(u - m.till_Eiv) > 10 * eps * m.till_Eiv) & (np.abs(u - m.till_Ecv) > 10 * eps * m.till_Ecv)
    rho, u = rho[away], u[away]
    p, cs = evaluate_eos(rho, u, m)
    keep = cs > 0
    rho, u, p, cs = rho[keep], u[keep], p[keep], cs[keep]
    reg = region(rho, u, m)
    assert all(np.count_nonzero(reg == k) >= 5 for k in range(4))
    hr = eps * rho
    hu = eps * np.maximum(u, m.till_Eiv)
    dpdrho = (evaluate_eos(rho + hr, u, m)[0] - evaluate_eos(rho - hr, u, m)[0]) / (2 * hr)
    dpdu = (evaluate_eos(rho, u + hu, m)[0] - evaluate_eos(rho, u - hu, m)[0]) / (2 * hu)
    c2_fd = dpdrho + p / rho**2 * dpdu
    # central differences: truncation ~ eps^2 * (log-derivative factors, up to ~(2 alpha x/eta)^2 ~ 1e3)
    # ~ 1e-7 at most, rounding ~ 1e-16 * scale / eps ~ 1e-11; measured <= 4.4e-9 of the term scale, so 1e-7
    scale = pressure_scale(rho, u, m) / rho * (1 + 2 * m.till_alpha * np.abs(m.rho0 / rho - 1))
    np.testing.assert_array_less(np.abs(cs**2 - c2_fd), 1e-7 * scale)


@pytest.mark.parametrize("name", ["basalt", "ice", "dunite"])
def test_tillotson_pressure_continuous(name):
    m = raw(name)
    eta = np.array([0.2, 0.5, 0.8, 0.95, 0.999])
    rho = eta * m.rho0
    for u_b in (m.till_Eiv, m.till_Ecv):
        d = 1e-9 * u_b
        p_lo, _ = evaluate_eos(rho, u_b - d, m)
        p_hi, _ = evaluate_eos(rho, u_b + d, m)
        slope = np.maximum(np.abs(evaluate_eos_derivatives(rho, u_b - d, m)[2]),
                           np.abs(evaluate_eos_derivatives(rho, u_b + d, m)[2]))
        # a jump would be O(p_e - p_c) ~ GPa; a continuous p moves by <= max|dp/du| 2d (+ rounding)
        bound = 2 * d * slope * 1.01 + 1e-12 * pressure_scale(rho, u_b, m)
        np.testing.assert_array_less(np.abs(p_hi - p_lo), bound)
    # and across rho = rho0 in the hot and intermediate regions (x -> 0 makes p_e -> p_c)
    u = np.array([0.5 * (m.till_Eiv + m.till_Ecv), 2 * m.till_Ecv])
    dr = 1e-9 * m.rho0
    p_lo, _ = evaluate_eos(m.rho0 - dr, u, m)
    p_hi, _ = evaluate_eos(m.rho0 + dr, u, m)
    np.testing.assert_array_less(np.abs(p_hi - p_lo), 1e-6 * pressure_scale(m.rho0, u, m))


def test_tillotson_reference_point_and_limits():
    b = load_material("basalt")
    p, cs = evaluate_eos(b.rho0, 0.0, b)
    assert p == pytest.approx(0.0, abs=1e-6)
    assert cs == pytest.approx(np.sqrt(b.till_A / b.rho0), rel=1e-13)  # c^2 = A/rho0 at the reference state
    # zero density and negative energy stay finite (eta floor, u evaluated at 0)
    p, cs = evaluate_eos(np.array([0.0, 0.5 * b.rho0]), np.array([1e6, -1e5]), b)
    assert np.all(np.isfinite(p)) and np.all(np.isfinite(cs))
    p_neg, _ = evaluate_eos(0.5 * b.rho0, -1e5, raw("basalt"))
    p_zero, _ = evaluate_eos(0.5 * b.rho0, 0.0, raw("basalt"))
    assert p_neg == p_zero


def test_minimum_pressure_cutoff_and_sound_speed_floor():
    b = load_material("basalt", {"p_min": -1e9}, source="test")
    braw = raw("basalt")
    rho, u = 0.9 * b.rho0, 0.0  # cold expanded: p = A mu + B mu^2 = -2.4 GPa
    p_raw, cs_raw = evaluate_eos(rho, u, braw)
    p, cs = evaluate_eos(rho, u, b)
    assert p_raw == pytest.approx(b.till_A * -0.1 + b.till_B * 0.01, rel=1e-12)
    assert cs_raw > 1000.0
    assert p == -1e9
    assert cs == pytest.approx(cs_raw, rel=1e-14)  # cut-off does not change c (computed from the EOS p)
    # library default for a solid: -A, inactive here
    assert evaluate_eos(rho, u, load_material("basalt"))[0] == pytest.approx(p_raw, rel=1e-14)
    # a fluid holds no tension (p_min = 0)
    w = load_material("water")
    assert evaluate_eos(0.9 * w.rho0, 0.0, w)[0] == 0.0
    # c^2 < 0 at eta = 0.3, u = 0 ((A + 2 B mu)/rho0 < 0): floored at cs_min = 1e-3 sqrt(A/rho0)
    _, cs = evaluate_eos(0.3 * b.rho0, 0.0, b)
    assert cs == pytest.approx(1e-3 * np.sqrt(b.till_A / b.rho0), rel=1e-14)


def test_murnaghan_against_formula():
    K0, n, rho0 = 35.7e9, 3.94, 2630.0
    m = material_from_dict("murn", {"eos": "murnaghan", "rho0": rho0, "bulk_modulus": K0, "murnaghan_n": n,
                                    "p_min": -np.inf, "cs_min": 0.0})
    eta = np.linspace(0.5, 2.0, 31)
    p, cs = evaluate_eos(eta * rho0, 1e5, m)
    np.testing.assert_allclose(p, K0 / n * (eta**n - 1.0), rtol=1e-12, atol=1e-3)
    np.testing.assert_allclose(cs**2, K0 / rho0 * eta ** (n - 1.0), rtol=1e-12)
    # linear rubber (n = 1): p = K (eta - 1), c^2 = K/rho0
    r = load_material("rubber")
    p, cs = evaluate_eos(np.array([0.9, 1.0, 1.1]), 0.0, r)
    np.testing.assert_allclose(p, [-0.1, 0.0, 0.1], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(cs, 1.0, rtol=1e-14)
    # tension cut-off
    m2 = material_from_dict("murn2", {"eos": "murnaghan", "rho0": rho0, "bulk_modulus": K0,
                                      "murnaghan_n": n, "p_min": -1e8})
    assert evaluate_eos(0.9 * rho0, 0.0, m2)[0] == -1e8


def test_ideal_gas_and_isothermal_against_formula(rng):
    g = load_material("ideal_gas")
    rho = rng.uniform(0.1, 2.0, 50)
    u = rng.uniform(0.1, 3.0, 50)
    p, cs = evaluate_eos(rho, u, g)
    np.testing.assert_allclose(p, 0.4 * rho * u, rtol=1e-14)
    np.testing.assert_allclose(cs, np.sqrt(1.4 * 0.4 * u), rtol=1e-14)
    # Sod left state: rho = 1, p = 1 -> u = 2.5
    assert evaluate_eos(1.0, 2.5, g)[0] == pytest.approx(1.0, rel=1e-15)
    # u < 0 gives no negative pressure (p_min = 0)
    assert evaluate_eos(1.0, -1.0, g)[0] == 0.0
    iso = material_from_dict("iso", {"eos": "isothermal", "rho0": 1.0, "cs0": 2.0})
    p, cs = evaluate_eos(rho, u, iso)
    np.testing.assert_allclose(p, 4.0 * rho, rtol=1e-15)
    np.testing.assert_allclose(cs, 2.0, rtol=1e-15)


def test_mixed_materials_by_index():
    mats = [load_material("basalt"), load_material("ice"), load_material("ideal_gas")]
    rho = np.array([2800.0, 950.0, 1.0, 2600.0])
    u = np.array([1e5, 1e5, 2.5, 5e6])
    mat = np.array([0, 1, 2, 0])
    p, cs = evaluate_eos(rho, u, mats, mat)
    for i in range(4):
        pi, ci = evaluate_eos(rho[i], u[i], mats[mat[i]])
        assert p[i] == pi and cs[i] == ci


def test_kernel_on_taichi_ndarrays():
    """The simulation passes Taichi ndarrays, not numpy arrays: same results."""
    import taichi as ti

    from taisph.materials import build_param_table
    from taisph.sph.eos import eos_kernel

    mats = [load_material("basalt"), load_material("ice")]
    rho_np = np.array([2500.0, 2800.0, 900.0, 1000.0])
    u_np = np.array([1e6, 2e7, 1e5, 4e6])
    mat_np = np.array([0, 0, 1, 1], dtype=np.int32)
    arrays = {}
    for key, arr, dt in (("rho", rho_np, ti.f64), ("u", u_np, ti.f64), ("mat", mat_np, ti.i32)):
        arrays[key] = ti.ndarray(dt, shape=arr.shape)
        arrays[key].from_numpy(arr)
    mp = ti.ndarray(ti.f64, shape=(2, build_param_table(mats).shape[1]))
    mp.from_numpy(build_param_table(mats))
    p = ti.ndarray(ti.f64, shape=4)
    cs = ti.ndarray(ti.f64, shape=4)
    eos_kernel(arrays["rho"], arrays["u"], arrays["mat"], mp, p, cs)
    p_ref, cs_ref = evaluate_eos(rho_np, u_np, mats, mat_np)
    np.testing.assert_array_equal(p.to_numpy(), p_ref)
    np.testing.assert_array_equal(cs.to_numpy(), cs_ref)


def test_zero_density_gives_finite_values():
    for name in ("ideal_gas", "rubber", "basalt", "water"):
        p, cs = evaluate_eos(0.0, 1.0, load_material(name))
        assert np.isfinite(p) and np.isfinite(cs), name
