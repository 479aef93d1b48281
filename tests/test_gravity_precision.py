"""TreeGravity's single-precision interactions (``interaction_precision="f32"``: the walk's lists and local
expansions in f32, tree._units): the same forces as in double precision to f32 round-off, in any units,
with the kernel-softening guarantee kept.

Tolerances: an f32 list entry carries a relative rounding of 2^-24 = 6e-8 in each offset and mass; a sum
of K terms in a fixed order (the walk's, vectorised) accumulates at most ~sqrt(K) of it relative to the
sum of the terms' magnitudes, and K <~ 1000 here, so ~2e-6 of the largest force even where the terms
cancel; 1e-5 of the largest force (and of the largest potential) bounds that with a margin and is still
four decades below what a wrong formula, unit or multipole would give (1e-3 ... O(1)).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taisph.config.loader import load_scenario
from taisph.errors import ConfigError
from taisph.gravity import DirectGravity, TreeGravity, gravity_solver
from taisph.simulation import Simulation
from tests.helpers import scenario
from tests.test_gravity_split import _support_pairs
from tests.test_gravity_tree import _random_set, _rel_errors, _solve, plummer_sphere

TOL = 1e-5


def _close(a, b, tol=TOL) -> bool:
    return bool(np.all(np.abs(a - b) <= tol * np.abs(b).max()))


@pytest.mark.parametrize("softening", ["kernel", "plummer"])
@pytest.mark.parametrize("ics", ["plummer", "clumped"])
def test_f32_equals_f64_and_keeps_the_error(rng, ics, softening):
    """The default walk (theta 0.6, local expansions) in f32 and in f64 on a Plummer sphere and on a
    clumped set (coincident particles, a clump of 51 identical positions, mixed h): the same forces and
    potentials to the f32 round-off, and the same RMS force error against the direct sum to 1 %."""
    if ics == "plummer":
        x = plummer_sphere(4000, rng)
        m = np.full(4000, 1.0 / 4000)
        h = np.full(4000, 0.05)
    else:
        x, m, h = _random_set(rng, 4000)
    eps = 0.05 if softening == "plummer" else 0.0
    out = {}
    for prec in ("f64", "f32"):
        tg = TreeGravity(len(x), G=1.0, softening=softening, eps=eps, interaction_precision=prec)
        assert tg.interaction_precision == prec
        out[prec] = _solve(tg, x, m, h if softening == "kernel" else None)
    a64, p64 = out["f64"]
    a32, p32 = out["f32"]
    assert np.isfinite(a32).all() and np.isfinite(p32).all()
    assert _close(a32, a64) and _close(p32, p64)
    assert not np.array_equal(a32, a64)                 # the f32 interactions were used
    d = DirectGravity(len(x), G=1.0, softening=softening, eps=eps)
    a_ref, p_ref = _solve(d, x, m, h if softening == "kernel" else None)
    e64 = _rel_errors(a64, a_ref, p64, p_ref)[0]
    e32 = _rel_errors(a32, a_ref, p32, p_ref)[0]
    assert 1e-5 < e64 < 2e-3                            # the tree's truncation error, not round-off
    assert abs(e32 - e64) <= 0.01 * e64


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(length=st.floats(-3.0, 9.0), mass=st.floats(-36.0, 36.0), shift=st.floats(-2.0, 2.0))
def test_f32_in_any_units(length, mass, shift):
    """The same bodies in units from mm to 1e9 m and from 1e-36 to 1e36 kg (an SI planet's second moment,
    ~1e38 kg m^2, would overflow f32 if stored as it is; without the walk's length or mass unit, in the
    lists or in the local expansions, this test fails), displaced by up to ~100 times their size from the
    origin: the f32 interactions give the f64 forces and potentials to f32 round-off."""
    rng = np.random.default_rng(3)
    x, m, h = _random_set(rng, 600)
    L, M = 10.0 ** length, 10.0 ** mass
    x = (x + 10.0 ** shift * 5.0) * L
    a64, p64 = _solve(TreeGravity(600, G=1.0, interaction_precision="f64"), x, m * M, h * L)
    a32, p32 = _solve(TreeGravity(600, G=1.0, interaction_precision="f32"), x, m * M, h * L)
    assert np.isfinite(a32).all() and np.isfinite(p32).all()
    assert _close(a32, a64) and _close(p32, p64)


def test_f32_softening_guarantee():
    """Every pair inside the kernel support (2 h_ij = 2 > the set's diameter): no node may act as a
    multipole, whatever theta, so the f32 walk is the direct sum to f32 round-off (a Newtonian multipole
    would be off by O(1))."""
    rng = np.random.default_rng(7)
    x = rng.uniform(0.0, 1.0, (400, 3))
    m = rng.uniform(1.0, 2.0, 400)
    h = np.full(400, 1.0)
    a, p = _solve(TreeGravity(400, theta=1.5, G=1.0, interaction_precision="f32"), x, m, h)
    a_ref, p_ref = _solve(DirectGravity(400, G=1.0), x, m, h)
    assert _close(a, a_ref) and _close(p, p_ref)


@pytest.mark.parametrize("sub", [1, 8])
def test_f32_kernel_pairs_cover_the_support(rng, sub):
    """theta = 0 in f32: the direct sum to f32 round-off, and every pair inside the support summed
    with the kernel (the split's support is widened by SUPPORT_MARGIN, so rounding adds at most pairs that
    lie just outside it)."""
    x, m, h = _random_set(rng, 1500)
    a_ref, p_ref = _solve(DirectGravity(len(x), G=1.0), x, m, h)
    tg = TreeGravity(len(x), theta=0.0, G=1.0, interaction_precision="f32")
    tg.sub_size = sub
    a, p = _solve(tg, x, m, h)
    assert _close(a, a_ref) and _close(p, p_ref)
    soft = tg.softened_pairs()
    assert _support_pairs(x, h) <= soft
    if sub == 1:
        assert soft <= _support_pairs(x, h * (1.0 + 1e-4))


def test_f32_walk_reproducible(rng):
    """Two f32 walks of the same particles, and a walk after a rebuild, give the same bits."""
    x, m, h = _random_set(rng, 3000)
    tg = TreeGravity(len(x), G=1.0, interaction_precision="f32")
    a1, p1 = _solve(tg, x, m, h)
    a2, p2 = _solve(tg, x, m, h)
    a3, p3 = _solve(TreeGravity(len(x), G=1.0, interaction_precision="f32"), x, m, h)
    assert np.array_equal(a1, a2) and np.array_equal(p1, p2)
    assert np.array_equal(a1, a3) and np.array_equal(p1, p3)


def test_interaction_precision_is_checked_and_passed_through():
    with pytest.raises(ConfigError, match="gravity.interaction_precision"):
        TreeGravity(10, interaction_precision="f16")
    assert gravity_solver("tree", 10, interaction_precision="f32").interaction_precision == "f32"
    assert isinstance(gravity_solver("direct", 10, interaction_precision="f32"), DirectGravity)
    assert TreeGravity(10).interaction_precision == "f64"


def test_scenario_schema_allows_exactly_the_solver_precisions():
    """The config room cannot import the gravity room (arrows point down), so its Literal repeats
    barnes_hut.INTERACTION_PRECISIONS: this keeps the two lists equal."""
    from typing import get_args

    from taisph.config.schema import GravityConfig
    from taisph.gravity.barnes_hut import INTERACTION_PRECISIONS

    allowed = get_args(GravityConfig.model_fields["interaction_precision"].annotation)
    assert set(allowed) == set(INTERACTION_PRECISIONS)
    assert GravityConfig().interaction_precision == TreeGravity(10).interaction_precision


def test_interaction_precision_from_a_scenario():
    """gravity.interaction_precision of a scenario file reaches the simulation's tree solver; a bad value is
    one ConfigError naming the file and the key."""
    sim = Simulation.from_file(scenario("gravity_merge"),
                               overrides=["setup.spacing=125e3", "gravity.interaction_precision=f32"])
    assert isinstance(sim.gravity, TreeGravity) and sim.gravity.interaction_precision == "f32"
    with pytest.raises(ConfigError) as err:
        load_scenario(scenario("gravity_merge"), overrides=["gravity.interaction_precision=f16"])
    assert err.value.key == "gravity.interaction_precision" and "gravity_merge.toml" in str(err.value)
