"""Eigen-decomposition of symmetric tensors used for principal stresses (artificial stress, fracture)."""

import numpy as np
import pytest

from taisph.sph.linalg import eig_numpy, max_eigenvalue_numpy, positive_part_numpy


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_reconstructs_and_matches_numpy(dim: int, rng: np.random.Generator) -> None:
    a = rng.normal(size=(200, dim, dim))
    a = 0.5 * (a + a.transpose(0, 2, 1))
    a[:20] = 0.0                                   # stress-free particles
    a[20:40] = np.eye(dim) * rng.normal(size=(20, 1, 1))   # isotropic (degenerate)
    a[40:60] *= np.eye(dim)                        # exactly diagonal
    lam, q = eig_numpy(a)
    assert np.all(np.isfinite(lam)) and np.all(np.isfinite(q))
    rec = np.einsum("nij,nj,nkj->nik", q, lam, q)
    assert np.max(np.abs(rec - a)) < 1e-12
    ortho = np.einsum("nji,njk->nik", q, q)
    assert np.max(np.abs(ortho - np.eye(dim))) < 1e-12
    assert np.allclose(np.sort(lam, axis=1), np.linalg.eigvalsh(a), atol=1e-12)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_positive_part_matches_numpy(dim: int, rng: np.random.Generator) -> None:
    """A⁺ = Q diag(max(λ, 0)) Qᵀ (the artificial stress's tensile part) on mixed, definite, degenerate tensors."""
    a = rng.normal(size=(600, dim, dim))
    a = 0.5 * (a + a.transpose(0, 2, 1))
    a[:20] = 0.0                                                  # stress-free
    a[20:40] = np.eye(dim) * rng.normal(size=(20, 1, 1))          # isotropic, either sign
    a[40:60] *= np.eye(dim)                                       # exactly diagonal
    a[60:80] = np.eye(dim) * 1e-3 + 1e-9 * a[60:80]               # nearly degenerate, positive
    a[80:100] = -np.eye(dim) * 2.0 + 0.1 * a[80:100]              # negative definite
    a[100:120] = np.eye(dim) * 2.0 + 0.1 * a[100:120]             # positive definite
    lam, q = np.linalg.eigh(a)
    ref = np.einsum("nab,nb,ncb->nac", q, np.maximum(lam, 0.0), q)
    out = positive_part_numpy(a)
    assert np.max(np.abs(out - ref)) < 1e-13 * max(1.0, np.abs(a).max())
    assert np.array_equal(out[80:100], np.zeros_like(out[80:100]))
    assert np.array_equal(out[100:120], a[100:120])
    if dim < 3:   # closed forms; the 3D mixed case goes through Jacobi's Q diag Qᵀ (symmetric to round-off)
        np.testing.assert_array_equal(out, out.transpose(0, 2, 1))


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_max_eigenvalue_matches_numpy(dim: int, rng: np.random.Generator) -> None:
    """The closed-form largest eigenvalue (fracture's largest principal stress) against numpy, including
    stress-free, isotropic, diagonal, nearly degenerate and two-fold degenerate tensors: within 1e-14 of the
    tensor's scale (a few ulp of ‖A‖, what a backward-stable method gives)."""
    a = rng.normal(size=(1000, dim, dim))
    a = 0.5 * (a + a.transpose(0, 2, 1))
    a[:20] = 0.0                                                  # stress-free
    a[20:40] = np.eye(dim) * rng.normal(size=(20, 1, 1))          # isotropic, either sign
    a[40:60] *= np.eye(dim)                                       # exactly diagonal
    a[60:80] = np.eye(dim) * 1e-3 + 1e-12 * a[60:80]              # nearly degenerate
    if dim == 3:                                                  # two equal eigenvalues, the third above or below
        q = np.linalg.qr(rng.normal(size=(40, 3, 3)))[0]
        lam = np.stack([np.ones(40), np.ones(40), np.where(np.arange(40) < 20, 3.0, -3.0)], axis=1)
        a[80:120] = np.einsum("nab,nb,ncb->nac", q, lam, q)
        noise = rng.normal(size=(20, 3, 3))
        a[140:160] = a[80:100] + 1e-7 * (noise + noise.transpose(0, 2, 1))   # the two largest nearly equal
    a[120:140] *= 1e8                                             # stress scale of rock (Pa)
    ref = np.linalg.eigvalsh(a)[:, -1]
    out = max_eigenvalue_numpy(a)
    scale = np.maximum(np.abs(a).max(axis=(1, 2)), 1e-300)
    assert np.max(np.abs(out - ref) / scale) < 1e-14
    assert np.array_equal(out[:20], np.zeros(20))
