r"""Tillotson in its expanded hot limit, where it is an ideal gas (Tillotson 1962; Melosh 1989, App. II).

For u ≥ E_cv and η = ρ/ρ₀ → 0 the exponentials of the expanded branch vanish and p = a ρ u: a gas with
γ − 1 = a, whose adiabatic sound speed is c² = ∂p/∂ρ + (p/ρ²) ∂p/∂u = a u + a² u = a (1 + a) u,
independent of ρ.  This holds down to any density, also below the code's floor η ≥ 1e-10, where p, its
derivatives and the ρ of p/ρ² must all be taken at the same floored density (the mutant that floors only
one of them survived the EOS tests; benchmarks/mutation/results.md).
"""

import numpy as np

from taisph.materials import load_material
from taisph.materials.evaluate import evaluate_eos


def test_expanded_hot_tillotson_has_the_ideal_gas_sound_speed() -> None:
    m = load_material("basalt")
    u = 2.0 * m.till_Ecv
    eta = np.array([1e-4, 1e-6, 1e-9, 1e-11, 1e-13])
    p, c = evaluate_eos(eta * m.rho0, np.full(eta.shape, u), m)
    c2 = m.till_a * (1.0 + m.till_a) * u
    assert c2 > m.cs_min**2
    assert np.allclose(c**2, c2, rtol=1e-10, atol=0.0)
    above_floor = eta >= 1e-10
    assert np.allclose(p[above_floor], m.till_a * eta[above_floor] * m.rho0 * u, rtol=1e-10, atol=0.0)
