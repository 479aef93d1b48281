"""Local (Taylor) expansions of the group walk: the expansion against direct sums, its use in TreeGravity."""

import numpy as np
import pytest
import taichi as ti

from taisph.gravity import DirectGravity, TreeGravity, tree
from tests.test_gravity_tree import _random_set, _rel_errors, _solve


@ti.kernel
def _expand_rows(wnode: ti.types.ndarray(), wmom: ti.types.ndarray(), lrow: ti.types.ndarray(), nl: ti.i32,
                 c: ti.types.ndarray(), xs: ti.types.ndarray(), nt: ti.i32, out: ti.types.ndarray(),
                 quad: ti.template(), traceless: ti.template()):
    for _ in range(1):
        loc = tree._m2l(ti.Vector([0.0] * tree.L_COLS), lrow, 0, nl, c[0], c[1], c[2], wnode, wmom, 0.0, quad,
                        traceless, 1.0, 1.0, ti.f64)          # f64, in the state's units
        tree._l2p(loc, 0, nt, c[0], c[1], c[2], xs, out, 1.0, 1.0, 1.0, ti.f64, True)


def _expand(src: np.ndarray, nl: int, c: np.ndarray, xs: np.ndarray, nt: int, out: np.ndarray, quad: bool,
            traceless: bool = True) -> None:
    """Local expansion about c of the nl nodes src[:, :nl] (local-list columns, see _node), evaluated at xs;
    ``traceless``: only the independent components summed (eps = 0, as the solver does without Plummer
    softening), else all of them."""
    wnode = np.zeros((nl, tree.W_COLS))
    wnode[:, tree.W_COM:tree.W_COM + 3] = src[:3, :nl].T
    wnode[:, tree.W_MASS] = src[3, :nl]
    wmom = np.ascontiguousarray(src[4:10, :nl].T)
    _expand_rows(wnode, wmom, np.arange(nl, dtype=np.int32), nl, c, xs, nt, out, quad, traceless)


def _node(xs: np.ndarray, ms: np.ndarray) -> np.ndarray:
    """A local-list column (com, mass, second moment xx yy zz xy xz yz) of the particles xs, ms."""
    com = (ms[:, None] * xs).sum(0) / ms.sum()
    d = xs - com
    mom = np.einsum("j,ja,jb->ab", ms, d, d)
    return np.concatenate((com, [ms.sum()], [mom[0, 0], mom[1, 1], mom[2, 2], mom[0, 1], mom[0, 2], mom[1, 2]]))


def _direct(t: np.ndarray, s: np.ndarray, ms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = t[:, None, :] - s[None, :, :]
    rr = np.linalg.norm(r, axis=2)
    return -(ms[None, :, None] * r / rr[..., None] ** 3).sum(1), -(ms / rr).sum(1)


def _le_errors(dist: float, rs: float, rt: float, quad: bool = True, traceless: bool = True) -> tuple[float, float]:
    """RMS relative error of acceleration and potential of one node's local expansion at 20 targets
    (radius rt about the expansion centre, the origin) from 40 sources (radius rs, at distance dist): the
    sources are +-pairs about their com, so the node's odd moments vanish."""
    rng = np.random.default_rng(7)
    d = rng.normal(size=(20, 3))
    d = rs * d / np.linalg.norm(d, axis=1)[:, None]
    direction = np.array([0.6, 0.64, -0.48])
    s = np.concatenate((d, -d)) + dist * direction
    ms = np.concatenate((np.linspace(0.5, 1.5, 20),) * 2)
    t = rng.normal(size=(20, 3))
    t = rt * t / np.linalg.norm(t, axis=1)[:, None] * rng.uniform(0.2, 1.0, (20, 1))
    out = np.zeros((20, 4))
    _expand(_node(s, ms)[:, None].copy(), 1, np.zeros(3), t, 20, out, quad, traceless)
    a, p = _direct(t, s, ms)
    ea = np.sqrt(np.mean(np.sum((out[:, :3] - a) ** 2, axis=1)) / np.mean(np.sum(a ** 2, axis=1)))
    ep = np.sqrt(np.mean((out[:, 3] - p) ** 2) / np.mean(p ** 2))
    return float(ea), float(ep)


@pytest.mark.parametrize("traceless", [True, False])
def test_local_expansion_orders(traceless):
    """Against direct sums, halving |R|/r: a point source, targets spread (radius 1): the acceleration error
    falls as (r/d)^5 and the potential error as (r/d)^6 (the monopole's acceleration is expanded to fourth
    order in y); a spread source (even moments only), point target: the source's hexadecapole leaves
    (r/d)^4; a small source (radius 0.3), spread targets: (r/d)^5 again (the quadrupole's acceleration to
    second order in y: without that term the (r_s/d)^2 (r_t/d)^2 error gives a ratio 2^4.4); both spread:
    (r/d)^4; without the quadrupole the (r/d)^2 term is back.  The same with all components summed and with
    the independent ones of the traceless coefficients only."""
    for rs, rt, qa, qp in ((1e-9, 1.0, 5, 6), (1.0, 1e-9, 4, 4), (0.3, 1.0, 5, 5), (1.0, 1.0, 4, 4)):
        e1 = _le_errors(10.0, rs, rt, traceless=traceless)
        e2 = _le_errors(20.0, rs, rt, traceless=traceless)
        lo = 4.75 if (rs, qa) == (0.3, 5) else qa - 0.4
        assert 2.0 ** lo < e1[0] / e2[0] < 2.0 ** (qa + 0.6), (rs, rt, e1, e2)
        assert 2.0 ** (qp - 0.4) < e1[1] / e2[1] < 2.0 ** (qp + 0.6), (rs, rt, e1, e2)
    ea, ep = _le_errors(10.0, 1.0, 1.0, traceless=traceless)
    assert ea < 1e-4 and ep < 1e-5
    mono = _le_errors(10.0, 1.0, 1e-9, quad=False, traceless=traceless)
    e2 = _le_errors(20.0, 1.0, 1e-9, quad=False, traceless=traceless)
    assert 2.0 ** 1.6 < mono[0] / e2[0] < 2.0 ** 2.6 and mono[0] > 10 * _le_errors(10.0, 1.0, 1e-9,
                                                                                 traceless=traceless)[0]


@pytest.mark.parametrize("quad", [True, False])
def test_traceless_expansion_equals_the_full_one(rng, quad):
    """eps = 0: the expansion summed by the independent components of its traceless coefficients (the
    others from the trace) is the full one to round-off: 50 nodes around the centre at distances 3-10 (the
    local terms of a group of radius ~1), 30 targets within radius 1; the sums of 50 terms of both differ
    by a few ulp of the largest term, <= 1e-13 of the largest value."""
    nl = 50
    direction = rng.normal(size=(nl, 3))
    com = direction / np.linalg.norm(direction, axis=1)[:, None] * rng.uniform(3.0, 10.0, (nl, 1))
    src = np.zeros((10, nl))
    for k in range(nl):
        src[:, k] = _node(com[k] + 0.3 * rng.normal(size=(5, 3)), rng.uniform(0.5, 2.0, 5))
    xs = rng.uniform(-0.6, 0.6, (30, 3))
    full, fast = np.zeros((30, 4)), np.zeros((30, 4))
    _expand(src, nl, np.zeros(3), xs, 30, full, quad, traceless=False)
    _expand(src, nl, np.zeros(3), xs, 30, fast, quad, traceless=True)
    assert np.abs(fast[:, :3] - full[:, :3]).max() <= 1e-13 * np.abs(full[:, :3]).max()
    assert np.abs(fast[:, 3] - full[:, 3]).max() <= 1e-13 * np.abs(full[:, 3]).max()


def test_local_expansion_exact_for_a_point_mass_at_the_centre():
    """Targets at the expansion centre: the expansion reduces to the multipole of the node there."""
    s = np.array([[5.0, 1.0, -2.0], [5.5, 0.5, -2.0]])
    ms = np.array([1.0, 2.0])
    out = np.zeros((1, 4))
    _expand(_node(s, ms)[:, None].copy(), 1, np.zeros(3), np.zeros((1, 3)), 1, out, True)
    a, p = _direct(np.zeros((1, 3)), s, ms)
    assert np.allclose(out[0, :3], a[0], rtol=2e-3) and abs(out[0, 3] - p[0]) < 1e-3 * abs(p[0])


def _two_clumps(rng, n=1200):
    x = np.concatenate((rng.normal(size=(n // 2, 3)) * 0.1, rng.normal(size=(n // 2, 3)) * 0.1 + [3.0, 0, 0]))
    m = rng.uniform(1.0, 2.0, n)
    h = np.full(n, 0.01)
    return x, m, h


def test_tree_with_local_expansions_vs_direct(rng):
    """Local expansions carry part of the far field (counted), the error stays that of the walk without
    them (same theta) within a factor 1.5, and it falls with theta."""
    x, m, h = _two_clumps(rng)
    a_ref, p_ref = _solve(DirectGravity(len(x), G=1.0), x, m, h)
    errs = {}
    for theta in (0.7, 0.5):
        for lr in (0.0, 0.8):
            tg = TreeGravity(len(x), theta=theta, G=1.0, local_ratio=lr)
            a, p = _solve(tg, x, m, h)
            errs[theta, lr] = _rel_errors(a, a_ref, p, p_ref)
            assert (tg.local_interactions() > 0) == (lr > 0)
    for theta in (0.7, 0.5):
        assert errs[theta, 0.8][0] < 1.5 * errs[theta, 0.0][0] and errs[theta, 0.8][1] < 1.5 * errs[theta, 0.0][1]
    assert errs[0.5, 0.8][0] < errs[0.7, 0.8][0] < 2e-3


def test_local_expansion_softening_guarantee():
    """Two clumps 0.9 apart that see each other through local expansions; five particles of the first with
    a kernel support reaching all others: no node may enter an expansion (or a multipole) acting on them,
    so their forces are the direct sum."""
    rng = np.random.default_rng(5)
    x = np.concatenate((rng.uniform(0.0, 0.1, (300, 3)), rng.uniform(0.0, 0.1, (300, 3)) + [1.0, 0.0, 0.0]))
    m = rng.uniform(1.0, 2.0, 600)
    h = np.full(600, 0.005)
    far = TreeGravity(600, theta=1.5, G=1.0)        # theta_L = THETA_L_MAX
    _solve(far, x, m, h)
    assert far.local_interactions() > 0
    h[:5] = 1.2             # support h_i + h_j > 1.11, the largest distance
    a_ref, p_ref = _solve(DirectGravity(600, G=1.0), x, m, h)
    tg = TreeGravity(600, theta=1.5, G=1.0)
    a, p = _solve(tg, x, m, h)
    assert np.allclose(a[:5], a_ref[:5], rtol=0, atol=1e-12 * np.abs(a_ref[:5]).max())
    assert np.allclose(p[:5], p_ref[:5], rtol=1e-12)


def test_local_list_overflow_flushes(rng, monkeypatch):
    """A local list of 3 entries (summed into the expansion whenever full): the same forces to round-off."""
    from taisph.gravity import barnes_hut

    x, m, h = _two_clumps(rng)
    ref = TreeGravity(len(x), G=1.0)
    a_ref, p_ref = _solve(ref, x, m, h)
    monkeypatch.setattr(barnes_hut, "LOCAL_CAP", 3)
    small = TreeGravity(len(x), G=1.0)
    a, p = _solve(small, x, m, h)
    assert small._lcap == 3 and small.local_interactions() == ref.local_interactions() > 0
    assert np.allclose(a, a_ref, rtol=0, atol=1e-13 * np.abs(a_ref).max())
    assert np.allclose(p, p_ref, rtol=1e-13)


@pytest.mark.parametrize("softening", ["kernel", "plummer"])
def test_local_expansions_with_both_softenings(rng, softening):
    x, m, h = _random_set(rng, 3000)
    kw = {"softening": "plummer", "eps": 0.05} if softening == "plummer" else {}
    a_ref, p_ref = _solve(DirectGravity(len(x), G=1.0, **kw), x, m, h)
    tg = TreeGravity(len(x), theta=0.6, G=1.0, **kw)
    a, p = _solve(tg, x, m, h)
    ea, ep = _rel_errors(a, a_ref, p, p_ref)
    assert tg.local_interactions() > 0 and ea < 2e-3 and ep < 3e-4


def test_bad_local_ratio_and_the_theta_l_cap():
    from taisph.errors import ConfigError
    from taisph.gravity.barnes_hut import THETA_L_MAX

    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ConfigError):
            TreeGravity(10, local_ratio=bad)
    assert TreeGravity(10, theta=0.5, local_ratio=0.9).theta_local == pytest.approx(0.45)
    assert TreeGravity(10, theta=1.5).theta_local == THETA_L_MAX
    assert TreeGravity(10, theta=0.0).theta_local == 0.0


def test_local_list_pool_too_small_is_regrown(rng, monkeypatch):
    """The walk's local lists need more blocks than the pool holds (one block per chunk to start with): the
    walk is repeated with a larger pool, with the same bits as a solver whose pool was large enough."""
    from taisph.gravity import barnes_hut

    x, m, h = _random_set(rng, 7000)
    ref = TreeGravity(len(x), G=1.0)
    a_ref, p_ref = _solve(ref, x, m, h)
    monkeypatch.setattr(barnes_hut, "LOCAL_STORE", 0)
    small = TreeGravity(len(x), G=1.0)
    small.build(x, m, h)
    assert small._lnext.shape[0] == small._nchunk
    per_chunk = ref._stats.to_numpy()[:ref._nchunk, 2]
    assert per_chunk.max() > tree.LBLOCK                      # so the small pool must overflow
    a, p = _solve(small, x, m, h)
    assert small._lnext.shape[0] > small._nchunk
    assert small.local_interactions() == ref.local_interactions()
    assert np.array_equal(a, a_ref) and np.array_equal(p, p_ref)
