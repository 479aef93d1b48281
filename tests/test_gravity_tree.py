"""Barnes-Hut tree: structure of the radix tree, node moments, and forces against direct summation."""

from __future__ import annotations

import numpy as np
import pytest

from taisph.errors import ConfigError, TaisphError
from taisph.gravity import DirectGravity, TreeGravity, gravity_solver


def plummer_sphere(n: int, rng: np.random.Generator, a: float = 1.0, rmax: float = 20.0) -> np.ndarray:
    """Positions of a Plummer (1911) sphere, M(<r)/M = r^3/(r^2 + a^2)^(3/2), by inverting M(<r)."""
    X = rng.uniform(1e-6, 1.0, n)
    r = np.minimum(a / np.sqrt(X ** (-2.0 / 3.0) - 1.0), rmax)
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1)[:, None] * r[:, None]


def uniform_cube(n: int, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, (n, 3))


def _random_set(rng: np.random.Generator, n: int = 3000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = rng.normal(size=(n, 3))
    x[::7] = x[1::7][: len(x[::7])]          # ~14 % of the particles sit exactly on another one
    x[-50:] = x[0]                          # and a clump of 51 identical positions
    m = rng.uniform(0.5, 2.0, n)
    h = rng.uniform(0.05, 0.2, n)
    return x, m, h


def _rel_errors(a, a_ref, p, p_ref) -> tuple[float, float]:
    """RMS over particles of |a - a_ref|/|a_ref| and of |pot - pot_ref|/|pot_ref|."""
    ea = np.sqrt(np.mean(np.sum((a - a_ref) ** 2, axis=1) / np.sum(a_ref ** 2, axis=1)))
    ep = np.sqrt(np.mean(((p - p_ref) / p_ref) ** 2))
    return float(ea), float(ep)


def _solve(solver, x, m, h) -> tuple[np.ndarray, np.ndarray]:
    acc = np.zeros((len(x), 3))
    pot = np.zeros(len(x))
    solver.compute(x, m, h, acc, pot)
    return acc, pot


# -- tree structure ---------------------------------------------------------------------------------

def test_tree_structure_and_moments(rng):
    x, m, h = _random_set(rng)
    n = len(x)
    tg = TreeGravity(n, theta=0.5, G=1.0)
    tg.build(x, m, h)
    t = tg.tree_arrays()
    perm, child, rng_ = t["perm"], t["child"], t["range"]
    assert np.array_equal(np.sort(perm), np.arange(n))              # a permutation
    assert np.all(np.diff(t["code"]) >= 0)                          # keys sorted
    assert np.all(t["code"] >= 0) and np.all(t["code"] < 2 ** 63 - 1)
    # Walk the tree from the root level by level: every sorted particle must be reached exactly once as a
    # leaf, and every internal node exactly once.
    seen_leaf = np.zeros(n, dtype=int)
    seen_node = np.zeros(n - 1, dtype=int)
    frontier = np.array([0])
    while frontier.size:
        internal = frontier[frontier < n - 1]
        np.add.at(seen_leaf, frontier[frontier >= n - 1] - (n - 1), 1)
        np.add.at(seen_node, internal, 1)
        frontier = child[internal].ravel()
    assert np.all(seen_leaf == 1)
    assert np.all(seen_node == 1)
    # Ranges: a node's range is the union of its children's disjoint, adjacent ranges; the root holds all.
    lo_of = lambda c: np.where(c >= n - 1, c - (n - 1), rng_[np.minimum(c, n - 2), 0])
    hi_of = lambda c: np.where(c >= n - 1, c - (n - 1), rng_[np.minimum(c, n - 2), 1])
    assert rng_[0, 0] == 0 and rng_[0, 1] == n - 1
    assert np.array_equal(lo_of(child[:, 0]), rng_[:, 0])
    assert np.array_equal(hi_of(child[:, 0]) + 1, lo_of(child[:, 1]))
    assert np.array_equal(hi_of(child[:, 1]), rng_[:, 1])
    assert np.all(t["parent"][child.ravel()] == np.repeat(np.arange(n - 1), 2))
    # Moments against direct sums over each node's particles (prefix sums in sorted order).
    xs, ms, hs = x[perm], m[perm], h[perm]
    assert np.array_equal(t["x_sorted"], xs)
    cm = np.concatenate(([0.0], np.cumsum(ms)))
    cmx = np.vstack((np.zeros(3), np.cumsum(ms[:, None] * xs, axis=0)))
    lo, hi = rng_[:, 0], rng_[:, 1] + 1
    mass = cm[hi] - cm[lo]
    # relative round-off of summing up to 3000 O(1) terms in different orders: ~1e-13
    assert np.allclose(t["mass"], mass, rtol=1e-12, atol=0)
    assert np.isclose(t["mass"][0], m.sum(), rtol=1e-13)
    com = (cmx[hi] - cmx[lo]) / mass[:, None]
    assert np.allclose(t["com"], com, rtol=0, atol=1e-11)
    for k in [0, 1, 5, n // 3, n // 2, n - 2]:          # a few nodes in full, each quantity directly
        sel = slice(lo[k], hi[k])
        d = xs[sel] - com[k]
        second = np.einsum("i,ia,ib->ab", ms[sel], d, d)
        quad = 3.0 * second - np.trace(second) * np.eye(3)
        scale = np.abs(second).max() + 1e-300
        assert np.allclose(t["second_moment"][k], second, rtol=0, atol=1e-10 * scale)
        assert np.allclose(t["quadrupole"][k], quad, rtol=0, atol=3e-10 * scale)
        assert abs(np.trace(t["quadrupole"][k])) < 1e-10 * scale
        assert np.array_equal(t["bbox_min"][k], xs[sel].min(axis=0))
        assert np.array_equal(t["bbox_max"][k], xs[sel].max(axis=0))
        assert t["h_max"][k] == hs[sel].max()


def test_depth_first_rows_and_skip_pointers(rng):
    """Node rows are a depth-first pre-order: left child next, right child after the left subtree, skip
    pointer past the subtree; checked against a serial pre-order traversal of the radix tree."""
    x, m, h = _random_set(rng, 500)
    n = len(x)
    tg = TreeGravity(n, G=1.0)
    tg.build(x, m, h)
    t = tg.tree_arrays()
    child, pre, skip = t["child"], t["pre"], t["skip"]
    order, stack = [], [0]
    while stack:                     # serial pre-order over the 999 nodes of a 500-particle tree (test only)
        v = stack.pop()
        order.append(v)
        if v < n - 1:
            stack += [child[v, 1], child[v, 0]]
    assert np.array_equal(pre[order], np.arange(2 * n - 1))
    count = np.concatenate((t["range"][:, 1] - t["range"][:, 0] + 1, np.ones(n, dtype=int)))
    assert np.array_equal(skip[pre], pre + 2 * count - 1)
    assert np.all(np.diff(pre[n - 1:]) > 0)       # leaves come in sorted (Morton) order


def _serial_preorder(child: np.ndarray, n: int) -> list:
    order, stack = [], [0]
    while stack:
        v = stack.pop()
        order.append(v)
        if v < n - 1:
            stack += [child[v, 1], child[v, 0]]
    return order


@pytest.mark.parametrize("n,dup", [(1, 0), (2, 0), (3, 0), (64, 64), (300, 120)])
def test_depth_first_rows_tiny_trees_and_equal_keys(rng, n, dup):
    """The top-down pre-order (tree.preorder_kernel) on trees of one to three particles and on trees whose
    particles share one position (equal Morton keys, split by index): rows equal a serial traversal's."""
    x = rng.normal(size=(n, 3))
    x[:dup] = x[0]
    tg = TreeGravity(n, G=1.0)
    tg.build(x, np.full(n, 1.0 / n), np.full(n, 0.1))
    t = tg.tree_arrays()
    pre, skip = t["pre"], t["skip"]
    assert np.array_equal(pre[_serial_preorder(t["child"], n)], np.arange(2 * n - 1))
    count = np.ones(2 * n - 1, dtype=int)
    count[:n - 1] = t["range"][:, 1] - t["range"][:, 0] + 1
    assert np.array_equal(skip[pre], pre + 2 * count - 1)


@pytest.mark.parametrize("leaf_size", [1, 8])
def test_leaf_membership(rng, leaf_size):
    x, m, h = _random_set(rng, 2000)
    n = len(x)
    tg = TreeGravity(n, G=1.0, leaf_size=leaf_size)
    tg.build(x, m, h)
    t = tg.tree_arrays()
    leaf = t["leaf_of"]
    pos = np.empty(n, dtype=int)
    pos[t["perm"]] = np.arange(n)                        # sorted position of each particle
    counts = np.bincount(leaf, minlength=2 * n - 1)
    for c in np.unique(leaf):                            # each leaf holds exactly the particles of its range
        lo, hi = (c - (n - 1),) * 2 if c >= n - 1 else tuple(t["range"][c])
        assert counts[c] == hi - lo + 1 <= leaf_size
        members = np.flatnonzero(leaf == c)
        assert np.array_equal(np.sort(pos[members]), np.arange(lo, hi + 1))
    assert counts.sum() == n                             # every particle in exactly one leaf


@pytest.mark.parametrize("leaf_size", [1, 8])
def test_rebuild_with_fewer_particles_and_reuse(rng, leaf_size):
    """One solver, several n (first n of larger arrays): equal to a fresh direct sum each time."""
    x, m, h = _random_set(rng, 1200)
    tg = TreeGravity(1500, theta=0.0, G=1.0, leaf_size=leaf_size)    # theta = 0 opens every node: exact
    d = DirectGravity(1500, G=1.0)
    for n in (1200, 300, 1, 2, 1000):
        acc = np.full((1200, 3), 7.0)
        pot = np.full(1200, 7.0)
        tg.compute(x, m, h, acc, pot, n=n)
        a_ref, p_ref = np.zeros((n, 3)), np.zeros(n)
        d.compute(x[:n], m[:n], h[:n], a_ref, p_ref)
        scale = np.abs(a_ref).max() + 1e-300
        assert np.allclose(acc[:n], a_ref, rtol=0, atol=1e-12 * scale)
        assert np.allclose(pot[:n], p_ref, rtol=1e-12, atol=1e-300)
        assert np.all(acc[n:] == 7.0) and np.all(pot[n:] == 7.0)      # entries beyond n untouched
        assert np.isclose(tg.potential_energy(), 0.5 * np.sum(m[:n] * p_ref), rtol=1e-12, atol=1e-300)


def test_softening_forces_opening():
    """Every pair inside the kernel support: no node may be used as a multipole, whatever theta."""
    rng = np.random.default_rng(7)
    x = rng.uniform(0.0, 1.0, (400, 3))
    m = rng.uniform(1.0, 2.0, 400)
    h = np.full(400, 1.0)                         # 2 h_ij = 2 > sqrt(3): all pairs softened
    acc, pot = _solve(TreeGravity(400, theta=1.5, G=1.0), x, m, h)
    a_ref, p_ref = _solve(DirectGravity(400, G=1.0), x, m, h)
    # exact up to summation-order round-off; a Newtonian multipole would be off by O(1)
    assert np.allclose(acc, a_ref, rtol=0, atol=1e-12 * np.abs(a_ref).max())
    assert np.allclose(pot, p_ref, rtol=1e-12)


def test_quadrupole_of_a_distant_cluster():
    """Field of one far cluster: monopole error ~ (b/d)^2, quadrupole error ~ (b/d)^3 (d = 100 b here)."""
    rng = np.random.default_rng(11)
    cluster = rng.uniform(-1.0, 1.0, (64, 3)) * np.array([1.0, 0.5, 0.25])
    x = np.vstack((cluster, [[100.0, 40.0, -30.0]]))
    m = np.concatenate((rng.uniform(1.0, 3.0, 64), [0.0]))
    h = np.full(65, 1e-3)
    a_ref, p_ref = _solve(DirectGravity(65, G=1.0), x, m, h)
    errs = {}
    for quad in (False, True):
        a, p = _solve(TreeGravity(65, theta=0.5, G=1.0, quadrupole=quad), x, m, h)
        errs[quad] = np.linalg.norm(a[-1] - a_ref[-1]) / np.linalg.norm(a_ref[-1])
    b_over_d = 1.0 / np.linalg.norm(x[-1])        # ~ 0.0089
    assert 1e-2 * b_over_d ** 2 < errs[False] < 3 * b_over_d ** 2
    assert errs[True] < 3 * b_over_d ** 3
    assert errs[True] < 0.05 * errs[False]


# -- accuracy against direct summation ----------------------------------------------------------------

def _accuracy(x, h, thetas=(0.7, 0.5, 0.3)) -> dict:
    n = len(x)
    m = np.full(n, 1.0 / n)
    a_ref, p_ref = _solve(DirectGravity(n, G=1.0), x, m, h)
    out = {}
    for quad in (True, False):
        for theta in thetas:
            a, p = _solve(TreeGravity(n, theta=theta, G=1.0, quadrupole=quad), x, m, h)
            out[quad, theta] = _rel_errors(a, a_ref, p, p_ref)
    return out


def _check_accuracy(errs: dict, bound_quad: float, bound_pot: float, label: str) -> None:
    print(f"\n{label}: RMS relative error (force, potential)")
    for (quad, theta), (ea, ep) in sorted(errs.items()):
        print(f"  {'quadrupole' if quad else 'monopole  '} theta={theta}: {ea:.2e} {ep:.2e}")
    assert errs[True, 0.5][0] < bound_quad
    assert errs[True, 0.5][1] < bound_pot
    for quad in (True, False):       # the error falls as theta decreases, for force and potential
        ea = [errs[quad, t][0] for t in (0.7, 0.5, 0.3)]
        ep = [errs[quad, t][1] for t in (0.7, 0.5, 0.3)]
        assert ea[0] > ea[1] > ea[2] and ep[0] > ep[1] > ep[2]
    for theta in (0.7, 0.5, 0.3):    # quadrupoles help at every theta
        assert errs[True, theta][0] < 0.5 * errs[False, theta][0]


@pytest.mark.parametrize("ics", ["plummer", "cube"])
def test_tree_vs_direct_4000(ics):
    # Measured at N = 4000 (seed 2): quadrupole theta=0.5 force 8.0e-4 (Plummer) / 1.2e-3 (cube), monopole
    # 3.8e-3 / 6.2e-3; potential 6e-5.  The RMS of relative errors is dominated by particles where the net
    # force nearly cancels (cube centre), more so at small N; bounds 1.5e-3 (force) and 2e-4 (potential).
    rng = np.random.default_rng(2)
    n = 4000
    x = plummer_sphere(n, rng) if ics == "plummer" else uniform_cube(n, rng)
    h = np.full(n, 0.02)
    _check_accuracy(_accuracy(x, h), 1.5e-3, 2e-4, f"{ics} N={n}")


@pytest.mark.slow
@pytest.mark.parametrize("ics", ["plummer", "cube"])
def test_tree_vs_direct_20000(ics):
    # The brief's criterion: RMS relative force error below 1e-3 at theta = 0.5 with quadrupoles.
    rng = np.random.default_rng(2)
    n = 20000
    x = plummer_sphere(n, rng) if ics == "plummer" else uniform_cube(n, rng)
    h = np.full(n, 0.01)
    _check_accuracy(_accuracy(x, h), 1e-3, 1e-4, f"{ics} N={n}")


def test_variable_kernel_softening_vs_direct(rng):
    """Overlapping, very different smoothing lengths (h from 0.02 to 0.6 in a unit cube)."""
    n = 3000
    x = uniform_cube(n, rng)
    h = 0.02 * np.exp(rng.uniform(0.0, np.log(30.0), n))
    m = rng.uniform(0.5, 1.5, n) / n
    a_ref, p_ref = _solve(DirectGravity(n, G=1.0), x, m, h)
    a, p = _solve(TreeGravity(n, theta=0.5, G=1.0), x, m, h)
    ea, ep = _rel_errors(a, a_ref, p, p_ref)
    assert ea < 1.5e-3 and ep < 2e-4                  # same bounds as the 4000-particle cube


def test_plummer_softening_tree_vs_direct(rng):
    n = 3000
    x = plummer_sphere(n, rng)
    m = np.full(n, 1.0 / n)
    for eps in (0.0, 0.05):
        a_ref, p_ref = _solve(DirectGravity(n, G=1.0, softening="plummer", eps=eps), x, m, None)
        a, p = _solve(TreeGravity(n, theta=0.5, G=1.0, softening="plummer", eps=eps), x, m, None)
        ea, ep = _rel_errors(a, a_ref, p, p_ref)
        assert ea < 1.5e-3 and ep < 2e-4


def test_bad_arguments():
    with pytest.raises(ConfigError):
        TreeGravity(10, theta=-0.1)
    with pytest.raises(ConfigError):
        TreeGravity(10, softening="spline")
    with pytest.raises(ConfigError):
        TreeGravity(10, leaf_size=0)
    with pytest.raises(ConfigError):
        gravity_solver("fmm", 10)
    assert isinstance(gravity_solver("direct", 10, theta=0.3), DirectGravity)
    assert gravity_solver("tree", 10, theta=0.3).theta == 0.3
    tg = TreeGravity(4, G=1.0)
    x = np.zeros((5, 3))
    with pytest.raises(TaisphError):                   # n beyond capacity
        tg.compute(x, np.ones(5), np.ones(5), np.zeros((5, 3)), np.zeros(5))
    with pytest.raises(TaisphError):                   # kernel softening without h
        tg.compute(x[:4], np.ones(4), None, np.zeros((4, 3)), np.zeros(4))
    with pytest.raises(TaisphError):                   # an output of the wrong dtype
        tg.compute(x[:4], np.ones(4), np.ones(4), np.zeros((4, 3), dtype=np.float32), np.zeros(4))


@pytest.mark.parametrize("n,dup", [(1, 0), (2, 0), (300, 120), (2000, 0)])
def test_climb_preorder_equals_top_down_preorder(rng, n, dup):
    """The GPU's parallel pre-order (tree.climb_preorder_kernel) gives the rows of the CPU's top-down pass."""
    from taisph.gravity import tree

    x = rng.normal(size=(n, 3))
    x[:dup] = x[0]
    tg = TreeGravity(n, G=1.0)
    tg.build(x, np.full(n, 1.0 / n), np.full(n, 0.1))
    pre = tg.tree_arrays()["pre"]
    tree.climb_preorder_kernel(n, tg._child, tg._parent, tg._rng, tg._pre)
    assert np.array_equal(tg._pre.to_numpy()[:2 * n - 1], pre)
