"""TreeGravity and DirectGravity with ``pot=None``: the acceleration only, equal to the full evaluation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from taisph.errors import TaisphError
from taisph.gravity import DirectGravity, TreeGravity
from tests.test_gravity_group import contract_particles
from tests.test_gravity_tree import _random_set, _solve


def _particles(ics: str, n: int, rng: np.random.Generator):
    if ics == "mixed":                       # coincident particles, a clump, h varying by 4x
        return _random_set(rng, n)
    return contract_particles(ics, n, rng)


# The accelerations without the potential are those of the full walk to round-off: the same interactions in
# the same order, only the compiler contracts the shared sub-expressions (1/r, 1/r^3, the kernel's powers of
# q) differently once the potential's terms are dead.  Measured on these sets (2026-12-24): 2.3-2.8e-16 of
# the largest acceleration in f64 (1e5 particles: 3.4e-16 ball, 4.2e-16 Plummer), 1.4-2.3e-7 in f32 (a few
# units of f32 round-off, 6e-8).  Bounds: 1e-13 (f64) and 1e-5 (f32), far below the tree's own error (~1e-3).
@pytest.mark.parametrize("ics", ["plummer", "ball", "mixed"])
@pytest.mark.parametrize("precision,tol", [("f64", 1e-13), ("f32", 1e-5)])
def test_acceleration_only_equals_the_full_walk(ics, precision, tol):
    rng = np.random.default_rng(21)
    x, m, h = _particles(ics, 4000, rng)
    tg = TreeGravity(len(x), G=1.0, interaction_precision=precision)
    acc, pot = _solve(tg, x, m, h)
    w = tg.potential_energy()
    acc_only = np.zeros_like(acc)
    tg.walk(acc_only)                                    # the same tree, no potential
    scale = np.abs(acc).max()
    assert np.abs(acc_only - acc).max() <= tol * scale
    with pytest.raises(TaisphError, match="without the potential"):
        tg.potential_energy()
    # a full walk afterwards is not disturbed by the one without the potential: the same bits as before
    acc2, pot2 = np.zeros_like(acc), np.zeros_like(pot)
    tg.walk(acc2, pot2)
    assert np.array_equal(acc2, acc) and np.array_equal(pot2, pot) and tg.potential_energy() == w


def test_acceleration_only_leaves_the_callers_potential_alone():
    """compute(..., pot=None) after a compute with pot: the earlier potential array is not written."""
    rng = np.random.default_rng(22)
    x, m, h = _particles("ball", 3000, rng)
    tg = TreeGravity(len(x), G=1.0)
    acc, pot = _solve(tg, x, m, h)
    kept = pot.copy()
    acc3 = np.zeros_like(acc)
    tg.compute(x + 1e-4, m, h, acc3)                     # moved: a refit or a build, then the walk
    assert np.array_equal(pot, kept)
    assert np.abs(acc3 - acc).max() < 1e-2 * np.abs(acc).max()


def test_direct_sum_without_potential_array():
    """DirectGravity with pot=None: the same accelerations (bits) and the same potential energy."""
    rng = np.random.default_rng(23)
    x, m, h = _random_set(rng, 700)
    d = DirectGravity(len(x), G=1.0)
    acc, _ = _solve(d, x, m, h)
    w = d.potential_energy()
    acc2 = np.zeros_like(acc)
    d.compute(x, m, h, acc2)
    assert np.array_equal(acc2, acc) and d.potential_energy() == w


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 600), seed=st.integers(0, 2**32 - 1), clump=st.floats(0.0, 0.5),
       h_spread=st.floats(1.0, 20.0))
def test_acceleration_only_on_random_sets(n, seed, clump, h_spread):
    """Any particle set -- from one particle up, part of it stacked on one point, smoothing lengths spread
    by up to 20x -- gives the full walk's accelerations without the potential, to round-off."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 3))
    x[: int(clump * n)] = x[0]
    m = rng.uniform(0.5, 2.0, n)
    h = 0.05 * rng.uniform(1.0, h_spread, n)
    tg = TreeGravity(600, G=1.0)
    acc, _ = _solve(tg, x, m, h)
    acc_only = np.zeros_like(acc)
    tg.walk(acc_only)
    assert np.abs(acc_only - acc).max() <= 1e-13 * max(np.abs(acc).max(), 1e-300)
