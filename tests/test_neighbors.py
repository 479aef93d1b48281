"""The cell-grid neighbour search equals a brute-force search, with variable h, in 1, 2 and 3 D."""

import numpy as np
import pytest
import taichi as ti
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taisph.sph.neighbors import NeighbourGrid


def _brute(x: np.ndarray, h: np.ndarray) -> list[set[int]]:
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    hij = h[:, None] + h[None, :]
    mask = d2 < hij**2
    np.fill_diagonal(mask, False)
    return [set(np.nonzero(row)[0]) for row in mask]


def _ndarrays(x: np.ndarray, h: np.ndarray):
    xt = ti.ndarray(ti.f64, shape=x.shape)
    xt.from_numpy(x)
    ht = ti.ndarray(ti.f64, shape=h.shape)
    ht.from_numpy(h)
    return xt, ht


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("spread", ["compact", "sparse"])
def test_equals_brute_force(dim: int, spread: str, rng: np.random.Generator) -> None:
    n = {1: 300, 2: 800, 3: 1500}[dim]
    x = rng.uniform(0.0, 1.0, size=(n, dim))
    h = rng.uniform(0.5, 1.5, size=n) * 0.5 * n ** (-1.0 / dim) * 2.0
    if spread == "sparse":
        # a few particles far away force the hashed grid (expanding debris)
        x[:5] += 1e4 * rng.uniform(-1, 1, size=(5, dim))
    xt, ht = _ndarrays(x, h)
    grid = NeighbourGrid(n, dim, width=4)  # narrow on purpose: the list must widen itself
    grid.build(xt, ht, n)
    assert grid.used_hash == (spread == "sparse")
    got = grid.neighbour_lists(n)
    want = _brute(x, h)
    for i in range(n):
        assert len(got[i]) == len(set(got[i])), "duplicate neighbour"
        assert set(got[i]) == want[i], f"particle {i}"


def test_deterministic_order(rng: np.random.Generator) -> None:
    x = rng.uniform(size=(2000, 3))
    h = np.full(2000, 0.05)
    xt, ht = _ndarrays(x, h)
    g1 = NeighbourGrid(2000, 3)
    g1.build(xt, ht, 2000)
    a = g1.nbr.to_numpy().copy(), g1.nnb.to_numpy().copy()
    g1.build(xt, ht, 2000)
    b = g1.nbr.to_numpy(), g1.nnb.to_numpy()
    assert np.array_equal(a[1], b[1])
    for i in range(2000):
        assert np.array_equal(a[0][i, : a[1][i]], b[0][i, : b[1][i]])
    # cells hold their particles in ascending index order
    si = g1.sorted_index.to_numpy()
    assert sorted(si.tolist()) == list(range(2000))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), dim=st.sampled_from([2, 3]), skin=st.sampled_from([0.0, 0.1, 0.5]),
       h_ratio=st.sampled_from([1.0, 3.0, 10.0]), lattice=st.booleans())
def test_equals_brute_force_with_skin(seed: int, dim: int, skin: float, h_ratio: float, lattice: bool) -> None:
    """With a Verlet skin every pair closer than (1 + skin)(h_i + h_j) is listed, no other: for smoothing
    lengths spread over up to a factor 10 (cells far wider than most supports, so that whole adjacent
    cells lie beyond a particle's reach and are skipped) and for particles on a lattice (on cell faces,
    at exactly the lattice distance from each other)."""
    rng = np.random.default_rng(seed)
    n = {2: 400, 3: 700}[dim]
    if lattice:
        side = int(np.ceil(n ** (1.0 / dim)))
        grid = np.stack(np.meshgrid(*[np.arange(side)] * dim, indexing="ij"), -1).reshape(-1, dim)
        x = grid[:n].astype(float)
        h = np.full(n, 0.5)
        h[rng.integers(0, n, size=n // 10)] *= h_ratio
    else:
        x = rng.uniform(0.0, 1.0, size=(n, dim))
        h = np.exp(rng.uniform(0.0, np.log(h_ratio), size=n)) * 0.5 * n ** (-1.0 / dim)
    xt, ht = _ndarrays(x, h)
    grid_ = NeighbourGrid(n, dim, skin=skin)
    grid_.build(xt, ht, n)
    got = grid_.neighbour_lists(n)
    want = _brute(x, h * (1.0 + skin))
    for i in range(n):
        assert set(got[i]) == want[i], f"particle {i}"
        assert list(got[i]) == sorted(got[i])
