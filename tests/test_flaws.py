"""Weibull flaws (Benz & Asphaug 1994/1995): thresholds, distribution over particles, reproducibility."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from taisph.errors import ConfigError
from taisph.setup.flaws import concat_flaws, draw_flaws, flaw_thresholds

K_BASALT, M_BASALT = 5e34, 8.5   # Benz & Asphaug 1994, m^-3


def test_thresholds_follow_weibull_exactly():
    n, vol = 5000, 2.0e-4
    f = draw_flaws(n, vol, K_BASALT, M_BASALT, seed=1)
    eps = np.sort(f.thresholds)
    # the whole set is eps_j = (j/(kV))^(1/m), j = 1..N_f (independent formula, direct powers)
    j = np.arange(1, f.n_flaws + 1)
    np.testing.assert_allclose(eps, (j / (K_BASALT * vol)) ** (1 / M_BASALT), rtol=1e-13)
    # cumulative number of flaws below eps equals floor(k V eps^m) (tested between thresholds)
    probe = np.sqrt(eps[:-1] * eps[1:])[::97]
    below = np.searchsorted(eps, probe, side="right")
    np.testing.assert_array_equal(below, np.floor(K_BASALT * vol * probe**M_BASALT))


def test_structure_and_coverage():
    n = 3000
    f = draw_flaws(n, 1.0, 1e61, 16.0, seed=7)
    assert f.offsets.shape == (n + 1,) and f.offsets.dtype == np.int64
    assert f.offsets[0] == 0 and f.offsets[-1] == f.n_flaws
    np.testing.assert_array_equal(np.diff(f.offsets), f.counts)
    assert f.counts.min() >= 1                          # every particle has a flaw
    assert f.n_flaws >= n * math.log(n)                 # at least N ln N
    # per-particle thresholds ascending
    seg = np.repeat(np.arange(n), f.counts)
    d = np.diff(f.thresholds)
    assert np.all(d[seg[1:] == seg[:-1]] > 0)
    np.testing.assert_allclose(f.weakest, [f.thresholds[a:b].min() for a, b in zip(f.offsets[:-1], f.offsets[1:],
                                                                                    strict=True)])
    # if more than ceil(N ln N) flaws were needed, the last one was the first flaw of its particle
    if f.n_flaws > math.ceil(n * math.log(n)):
        owner = seg[np.argmax(f.thresholds)]
        assert f.counts[owner] == 1


def test_counts_are_poisson():
    # each flaw goes to a uniformly random particle: counts ~ multinomial ~ Poisson(lambda = N_f/N).
    # Chi-square goodness of fit with bins of expected count >= 5; fixed seed, threshold p > 1e-3.
    n = 20000
    f = draw_flaws(n, 1.0, K_BASALT, M_BASALT, seed=3)
    lam = f.n_flaws / n
    # coupon collector: covering all N particles takes N (ln N + G) draws, G Gumbel-distributed
    # (mean 0.577, P(G > 6) = 0.25%)
    assert math.log(n) <= lam < math.log(n) + 6
    kmax = int(f.counts.max())
    observed = np.bincount(f.counts, minlength=kmax + 1).astype(float)
    expected = n * stats.poisson.pmf(np.arange(kmax + 1), lam)
    expected[-1] += n * stats.poisson.sf(kmax, lam)
    # merge the tails into bins of expected >= 5
    acc_o, acc_e, obs_b, exp_b = 0.0, 0.0, [], []
    for o, e in zip(observed, expected, strict=True):
        acc_o += o
        acc_e += e
        if acc_e >= 5:
            obs_b.append(acc_o)
            exp_b.append(acc_e)
            acc_o = acc_e = 0.0
    obs_b[-1] += acc_o
    exp_b[-1] += acc_e
    chi2 = sum((o - e) ** 2 / e for o, e in zip(obs_b, exp_b, strict=True))
    p = stats.chi2.sf(chi2, len(obs_b) - 2)
    assert p > 1e-3, (chi2, len(obs_b))
    assert f.counts.var() == pytest.approx(lam, rel=0.05)   # Poisson: variance = mean (5% ~ 5 sigma)


def test_reproducible():
    a = draw_flaws(1000, 1.0, 1e61, 16.0, seed=11)
    b = draw_flaws(1000, 1.0, 1e61, 16.0, seed=11)
    c = draw_flaws(1000, 1.0, 1e61, 16.0, seed=12)
    for x, y in [(a.offsets, b.offsets), (a.thresholds, b.thresholds), (a.counts, b.counts)]:
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a.counts, c.counts)


def test_n_flaws_minimum_and_small_bodies():
    f = draw_flaws(100, 1.0, 1e61, 16.0, seed=1, n_flaws=5000)
    assert f.n_flaws == 5000
    g = draw_flaws(100, 1.0, 1e61, 16.0, seed=1, n_flaws=10)   # too few: continue until all are covered
    assert g.counts.min() == 1 and g.n_flaws >= 100
    one = draw_flaws(1, 1.0, 1e61, 16.0, seed=0)
    assert one.n_flaws == 1 and one.thresholds[0] == pytest.approx((1 / 1e61) ** (1 / 16))


def test_huge_kv_is_finite():
    eps = flaw_thresholds(10, 1e12, 1e61, 16.0)   # k V = 1e73
    assert np.all(np.isfinite(eps)) and np.all(eps > 0)
    assert eps[0] == pytest.approx(10 ** (-73 / 16), rel=1e-12)


def test_concat():
    a = draw_flaws(50, 1.0, 1e46, 9.1, seed=1)
    b = draw_flaws(70, 2.0, 1e61, 16.0, seed=2)
    c = concat_flaws([a, b])
    assert c.n_particles == 120 and c.n_flaws == a.n_flaws + b.n_flaws
    i = 60
    np.testing.assert_array_equal(c.thresholds[c.offsets[i]:c.offsets[i + 1]],
                                  b.thresholds[b.offsets[i - 50]:b.offsets[i - 49]])


@pytest.mark.parametrize("k,m,key", [(0.0, 9.0, "weibull.k"), (-1e34, 9.0, "weibull.k"),
                                     (1e34, 0.0, "weibull.m"), (1e34, -2.0, "weibull.m"),
                                     (float("nan"), 9.0, "weibull.k")])
def test_errors(k, m, key):
    with pytest.raises(ConfigError) as e:
        draw_flaws(100, 1.0, k, m, seed=0)
    assert e.value.key == key
    with pytest.raises(ConfigError):
        draw_flaws(0, 1.0, 1e34, 9.0, seed=0)
    with pytest.raises(ConfigError):
        draw_flaws(10, -1.0, 1e34, 9.0, seed=0)


def test_layered_body_draws_flaws_per_material() -> None:
    """A basalt core under an ice mantle: each layer's flaws follow its own material's Weibull law."""
    from taisph.config import validate_scenario
    from taisph.materials.scenario import scenario_materials
    from taisph.setup.scene import build_scene

    data = {
        "simulation": {"dim": 3, "end_time": 1.0},
        "bodies": [{"material": "basalt", "shape": {"type": "sphere", "radius": 1.0}, "spacing": 0.1,
                    "layers": [{"material": "basalt", "outer_fraction": 0.7}, {"material": "ice"}]}],
    }
    cfg = validate_scenario(data)
    mats = scenario_materials(cfg)
    scene = build_scene(cfg, mats)
    offsets = scene.extra["flaw_offset"]
    counts = scene.extra["n_flaws"]
    assert np.all(counts >= 1)
    for name in ("basalt", "ice"):
        idx = [i for i, m in enumerate(scene.material) if mats[m].name == name]
        mat = mats[[m.name for m in mats].index(name)]
        thr = np.concatenate([scene.flaw_thresholds[offsets[i]:offsets[i] + counts[i]] for i in idx])
        volume = float((scene.m[idx] / scene.rho[idx]).sum())
        # the j-th smallest threshold is (j / (k V))^(1/m) exactly (the construction), per material
        j = np.arange(1, len(thr) + 1)
        assert np.allclose(np.sort(thr), (j / (mat.weibull_k * volume)) ** (1.0 / mat.weibull_m), rtol=1e-10)
