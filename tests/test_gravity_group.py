"""Group (bucket) walk and refit-only updates of TreeGravity: accuracy at the defaults, refit, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from taisph.errors import ConfigError
from taisph.gravity import DirectGravity, TreeGravity
from taisph.gravity.barnes_hut import GROUP_SIZE, LEAF_SIZE, THETA
from tests.helpers import outputs_by_thread_count
from tests.test_gravity_tree import _random_set, _rel_errors, _solve, plummer_sphere


def uniform_ball(n: int, rng: np.random.Generator) -> np.ndarray:
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    return u * rng.uniform(0.0, 1.0, n)[:, None] ** (1.0 / 3.0)


def _spacing(n: int) -> float:
    return (4.0 * math.pi / 3.0 / n) ** (1.0 / 3.0)


def contract_particles(ics: str, n: int, rng: np.random.Generator):
    """The accuracy contract's particles: a Plummer sphere or a uniform ball, equal masses 1/n, kernel
    softening h = 1.2 mean spacings (as benchmarks/bench_gravity.py --peer); (x, m, h)."""
    x = plummer_sphere(n, rng) if ics == "plummer" else uniform_ball(n, rng)
    return x, np.full(n, 1.0 / n), np.full(n, 1.2 * _spacing(n))


# RMS relative force error of pytreegrav 1.5 (theta = 0.5, monopole, softening 2h, the same M4 kernel) on
# exactly the particles of test_default_accuracy_vs_direct, against its own brute-force sum (measured
# 2026-12-21): the accuracy contract of the defaults is to stay below these.
PYTREEGRAV_ERR_4000 = {"plummer": 1.17e-3, "ball": 3.17e-3}


@pytest.mark.parametrize("ics", ["plummer", "ball"])
def test_default_accuracy_vs_direct(ics):
    """At the default (theta, group, leaf) the RMS relative force error stays below pytreegrav's at
    theta = 0.5 on the same particles (PYTREEGRAV_ERR_4000; the contract of benchmarks/README.md), and the
    potential error below 2e-4.  Kernel softening, h = 1.2 spacing.  (Measured at the defaults (0.6, 48, 4):
    3.5e-4 Plummer, 7.7e-4 ball; with groups of 32, 4.3e-4 and 9.0e-4.)"""
    n = 4000
    x, m, h = contract_particles(ics, n, np.random.default_rng(3))
    a_ref, p_ref = _solve(DirectGravity(n, G=1.0), x, m, h)
    tg = TreeGravity(n, theta=THETA, G=1.0)
    assert (tg.group_size, tg.leaf_size) == (GROUP_SIZE, LEAF_SIZE)
    a, p = _solve(tg, x, m, h)
    ea, ep = _rel_errors(a, a_ref, p, p_ref)
    assert ea < PYTREEGRAV_ERR_4000[ics] and ep < 2e-4


def test_default_mixed_h_and_duplicates_vs_direct(rng):
    """Mixed smoothing lengths (0.02 .. 0.6 in a unit cube) at the defaults: same bounds."""
    n = 3000
    x = rng.uniform(-1.0, 1.0, (n, 3))
    h = 0.02 * np.exp(rng.uniform(0.0, np.log(30.0), n))
    m = rng.uniform(0.5, 1.5, n) / n
    a_ref, p_ref = _solve(DirectGravity(n, G=1.0), x, m, h)
    a, p = _solve(TreeGravity(n, theta=THETA, G=1.0), x, m, h)
    ea, ep = _rel_errors(a, a_ref, p, p_ref)
    assert ea < 1.5e-3 and ep < 2e-4


@pytest.mark.parametrize("group_size,leaf_size", [(16, 4), (32, 1), (7, 7), (1, 1)])
def test_group_walk_exact_at_theta_zero(rng, group_size, leaf_size):
    """theta = 0 opens every node: the group walk is direct summation (coincident particles included)."""
    x, m, h = _random_set(rng, 1500)
    a_ref, p_ref = _solve(DirectGravity(len(x), G=1.0), x, m, h)
    a, p = _solve(TreeGravity(len(x), theta=0.0, G=1.0, group_size=group_size, leaf_size=leaf_size), x, m, h)
    assert np.allclose(a, a_ref, rtol=0, atol=1e-12 * np.abs(a_ref).max())
    assert np.allclose(p, p_ref, rtol=1e-12)


def test_group_walk_softening_guarantee():
    """Two clumps 0.9 apart, five particles of the first with a kernel support reaching all others: no
    multipole may act on them or contain them, whatever theta, so their forces are the direct sum."""
    rng = np.random.default_rng(5)
    x = np.concatenate((rng.uniform(0.0, 0.1, (300, 3)), rng.uniform(0.0, 0.1, (300, 3)) + [1.0, 0.0, 0.0]))
    m = rng.uniform(1.0, 2.0, 600)
    h = np.full(600, 0.005)
    h[:5] = 1.2             # 5 particles of the first clump: support h_i + h_j > 1.11, the largest distance
    a_ref, p_ref = _solve(DirectGravity(600, G=1.0), x, m, h)
    a, p = _solve(TreeGravity(600, theta=1.5, G=1.0), x, m, h)
    far = TreeGravity(600, theta=1.5, G=1.0)
    a_far, _ = _solve(far, x, m, np.full(600, 0.005))
    a_far_ref, _ = _solve(DirectGravity(600, G=1.0), x, m, np.full(600, 0.005))
    assert np.abs(a_far - a_far_ref).max() > 1e-8 * np.abs(a_far_ref).max()   # multipoles do act there
    assert np.allclose(a[:5], a_ref[:5], rtol=0, atol=1e-12 * np.abs(a_ref[:5]).max())
    assert np.allclose(p[:5], p_ref[:5], rtol=1e-12)


def test_same_force_twice_bit_identical(rng):
    x, m, h = _random_set(rng, 3000)
    a1, p1 = _solve(TreeGravity(len(x), G=1.0), x, m, h)
    a2, p2 = _solve(TreeGravity(len(x), G=1.0), x, m, h)
    assert np.array_equal(a1, a2) and np.array_equal(p1, p2)


def test_refit_on_unchanged_positions_equals_fresh_build(rng):
    x, m, h = _random_set(rng, 3000)
    tg = TreeGravity(len(x), G=1.0, rebuild_interval=8)
    a1, p1 = _solve(tg, x, m, h)
    a2, p2 = _solve(tg, x, m, h)
    assert (tg.builds, tg.refits) == (1, 1)
    assert np.array_equal(a1, a2) and np.array_equal(p1, p2)
    m2 = m * rng.uniform(0.9, 1.1, len(m))          # new masses and h on the old topology
    h2 = h * rng.uniform(0.9, 1.1, len(h))
    a3, p3 = _solve(tg, x, m2, h2)
    assert tg.refits == 2
    a4, p4 = _solve(TreeGravity(len(x), G=1.0), x, m2, h2)
    scale = np.abs(a4).max()
    assert np.allclose(a3, a4, rtol=0, atol=1e-13 * scale) and np.allclose(p3, p4, rtol=1e-13)


@pytest.mark.parametrize("ics", ["plummer", "ball"])
def test_refit_within_skin_keeps_accuracy(ics):
    """Particles moved by up to the skin: refitted, not rebuilt, and still within the accuracy bound of a
    fresh build (the walk tests true node boxes; only its efficiency degrades)."""
    rng = np.random.default_rng(4)
    n = 4000
    x, m, h = contract_particles(ics, n, rng)
    tg = TreeGravity(n, theta=THETA, G=1.0, rebuild_interval=8)
    _solve(tg, x, m, h)
    skin = math.sqrt(tg._skin2)
    d = rng.normal(size=(n, 3))
    x2 = x + 0.999 * skin * d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(0.0, 1.0, n)[:, None]
    x2[::10] = x[::10] + 0.999 * skin * d[::10] / np.linalg.norm(d[::10], axis=1)[:, None]
    a, p = _solve(tg, x2, m, h)
    assert (tg.builds, tg.refits) == (1, 1)
    a_ref, p_ref = _solve(DirectGravity(n, G=1.0), x2, m, h)
    ea, ep = _rel_errors(a, a_ref, p, p_ref)
    a_new, p_new = _solve(TreeGravity(n, theta=THETA, G=1.0), x2, m, h)
    ea_new, ep_new = _rel_errors(a_new, a_ref, p_new, p_ref)
    assert ea < 1.5e-3 and ep < 2e-4
    assert ea < 1.5 * ea_new


def test_rebuild_beyond_skin_and_every_interval(rng):
    x, m, h = _random_set(rng, 2000)
    tg = TreeGravity(len(x), G=1.0, rebuild_interval=3)
    acc, pot = np.zeros((len(x), 3)), np.zeros(len(x))
    tg.compute(x, m, h, acc, pot)
    skin = math.sqrt(tg._skin2)
    assert skin > 0.0
    x2 = x.copy()
    x2[17, 0] += 1.01 * skin                        # one particle beyond the skin: rebuild
    tg.compute(x2, m, h, acc, pot)
    assert (tg.builds, tg.refits) == (2, 0)
    for _ in range(4):                              # interval 3: build, refit, refit, build, refit, ...
        tg.compute(x2, m, h, acc, pot)
    assert (tg.builds, tg.refits) == (3, 3)
    tg.compute(x2[:1500], m[:1500], h[:1500], acc, pot)   # another n: rebuild
    assert tg.builds == 4
    a_ref, p_ref = _solve(DirectGravity(1500, G=1.0), x2[:1500], m[:1500], h[:1500])
    assert _rel_errors(acc[:1500], a_ref, pot[:1500], p_ref)[0] < 1.5e-3
    never = TreeGravity(len(x), G=1.0, rebuild_interval=1)
    for _ in range(2):
        never.compute(x, m, h, acc, pot)
    assert (never.builds, never.refits) == (2, 0)


def test_bad_group_and_refit_arguments():
    for kw in ({"group_size": 0}, {"skin": -1.0}, {"skin": math.nan}, {"rebuild_interval": 0}):
        with pytest.raises(ConfigError):
            TreeGravity(10, **kw)


_THREADS_SCRIPT = """
import sys
import numpy as np
import taisph.runtime as runtime
runtime.init("cpu", "f64", threads=int(sys.argv[1]))
from taisph.gravity import TreeGravity
from tests.test_gravity_tree import _random_set
x, m, h = _random_set(np.random.default_rng(11), 6001)
tg = TreeGravity(len(x), G=1.0, rebuild_interval=4)
acc, pot = np.zeros((len(x), 3)), np.zeros(len(x))
tg.compute(x, m, h, acc, pot)
x2 = x + 1e-3 * np.random.default_rng(12).normal(size=x.shape)
acc2, pot2 = np.zeros_like(acc), np.zeros_like(pot)
tg.compute(x2, m, h, acc2, pot2)                     # a refit
assert tg.refits == 1
w = tg.potential_energy()
acc3 = np.zeros_like(acc)
tg.walk(acc3)                                        # the acceleration only
np.savez(sys.argv[2], acc=acc, pot=pot, acc2=acc2, pot2=pot2, w=w, acc3=acc3)
"""


def test_bit_identical_with_one_and_two_threads(tmp_path):
    """Forces, potentials and the potential energy of a build and of a refit, and the forces of a walk
    without the potential, are the same bits with 1 and with 2 CPU threads (each bucket sums its list in a
    fixed order; the energy is summed in fixed blocks)."""
    out = outputs_by_thread_count(_THREADS_SCRIPT, tmp_path)
    for key in ("acc", "pot", "acc2", "pot2", "w", "acc3"):
        assert np.array_equal(out[1][key], out[2][key]), key


def test_interaction_list_overflow_flushes(rng, monkeypatch):
    """Lists far shorter than a walk's (5 multipoles, 7 particles; a leaf of 8 still fits): evaluated and
    emptied whenever full, the same forces as with the default lists to round-off, the same interactions."""
    from taisph.gravity import barnes_hut

    x, m, h = _random_set(rng, 2000)
    ref = TreeGravity(len(x), G=1.0, leaf_size=8)
    a_ref, p_ref = _solve(ref, x, m, h)
    monkeypatch.setattr(barnes_hut, "LIST_CAP", (5, 7))
    small = TreeGravity(len(x), G=1.0, leaf_size=8)
    a, p = _solve(small, x, m, h)
    assert small._mcap == 5 and small._pcap == 8
    assert small.interactions() == ref.interactions() and min(ref.interactions()) > 0
    assert np.allclose(a, a_ref, rtol=0, atol=1e-13 * np.abs(a_ref).max())
    assert np.allclose(p, p_ref, rtol=1e-13)
