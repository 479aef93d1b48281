"""The one specification of the material parameters: column blocks, names, Material fields, registries;
and the stiffened-gas EOS (the worked example of adding an EOS) against its formula."""

from __future__ import annotations

import dataclasses
import importlib

import numpy as np
import pytest

from taisph.errors import ConfigError
from taisph.materials import PARAMETERS, Material, load_material, material_from_dict
from taisph.materials.evaluate import evaluate_eos, evaluate_eos_derivatives
from taisph.sph import matparams as M
from taisph.sph.eos import EOS_MODELS
from taisph.sph.params import TAB_START, Block
from taisph.sph.yield_models import YIELD_MODELS

DECLARING_MODULES = [
    "taisph.sph.params", "taisph.sph.matparams", "taisph.sph.strength", "taisph.sph.porosity",
    *(f"taisph.sph.eos.{m.name}" for m in EOS_MODELS),
    *(f"taisph.sph.yield_models.{m.name}" for m in YIELD_MODELS if m.params is not None),
]


def test_blocks_tile_the_scalar_columns_and_end_at_tab_start():
    cols = sorted(c for b in M.BLOCKS for c in b.columns)
    assert cols == list(range(M.N_PARAMS)) and M.N_PARAMS == TAB_START
    assert M.PARAM_NAMES == tuple(M.COLUMN_OF) and len(set(M.PARAM_NAMES)) == M.N_PARAMS
    assert all(M.PARAM_INDEX[n] == i for i, n in enumerate(M.PARAM_NAMES))


@pytest.mark.parametrize("module", DECLARING_MODULES)
def test_module_level_column_constants_match_their_declaration(module):
    """`TIL_A, ... = PARAMS.columns` unpacks in declaration order: a reordered line would be caught here."""
    mod = importlib.import_module(module)
    blocks = [b for b in vars(mod).values() if isinstance(b, Block)]
    assert blocks, module
    for block in blocks:
        for p in block.params:
            if p.column is not None:
                assert getattr(mod, p.column) == M.COLUMN_OF[p.column] == getattr(M, p.column), p.column
                assert isinstance(getattr(mod, p.column), int)   # a Python int: a constant in the kernels


def test_material_fields_and_keys_follow_the_specification():
    fields = {f.name for f in dataclasses.fields(Material)}
    assert fields == {p.field for p in M.SPEC} | {"name", "weibull_alternatives", "citations"}
    assert list(PARAMETERS) == [p.key for p in M.SPEC]
    assert {k for k, (_, col) in PARAMETERS.items() if col is not None} == \
        {p.key for p in M.SPEC if p.column is not None}


def test_model_ids_are_unique_and_named():
    for models in (EOS_MODELS, YIELD_MODELS):
        assert len({m.id for m in models}) == len(models) and len({m.name for m in models}) == len(models)
    assert M.EOS_NAMES == {m.name: m.id for m in EOS_MODELS}
    assert load_material("basalt").param_row()[M.EOS_ID] == M.EOS_NAMES["tillotson"]


# ---- stiffened gas: p = (γ − 1) ρ u − γ p∞ (water-like γ = 4.4, p∞ = 6e8 Pa, Saurel & Abgrall 1999)
GAMMA, P_INF = 4.4, 6e8


def _stiffened(p_inf=P_INF):
    return material_from_dict("sg", {"eos": "stiffened_gas", "gamma": GAMMA, "p_inf": p_inf, "rho0": 1000.0},
                              source="test")


def test_stiffened_gas_pressure_derivatives_and_sound_speed_against_the_formula():
    m = _stiffened()
    rng = np.random.default_rng(3)
    rho = rng.uniform(900.0, 1500.0, 200)
    u = rng.uniform(1e6, 3e6, 200)        # p + p∞ = (γ − 1)(ρu − p∞) > 0
    p, dpdrho, dpdu = evaluate_eos_derivatives(rho, u, m)
    p_ref = (GAMMA - 1.0) * rho * u - GAMMA * P_INF
    np.testing.assert_allclose(p, p_ref, rtol=1e-13)
    np.testing.assert_allclose(dpdrho, (GAMMA - 1.0) * u, rtol=1e-14)
    np.testing.assert_allclose(dpdu, (GAMMA - 1.0) * rho, rtol=1e-14)
    # c² = γ (p + p∞)/ρ: the textbook form, independent of the identity the kernel evaluates
    _, cs = evaluate_eos(rho, u, m)
    np.testing.assert_allclose(cs, np.sqrt(GAMMA * (p_ref + P_INF) / rho), rtol=1e-12)
    # defaults: K = γ p∞ (ρc² at p = 0), no tension for a fluid
    assert m.K == pytest.approx(GAMMA * P_INF) and m.p_min == 0.0
    assert evaluate_eos(1000.0, 0.0, m)[0] == 0.0          # p = −γ p∞ cut at p_min = 0


def test_stiffened_gas_without_stiffening_is_the_ideal_gas():
    sg = _stiffened(p_inf=0.0)
    ig = material_from_dict("ig", {"eos": "ideal_gas", "gamma": GAMMA, "rho0": 1000.0})
    rho, u = np.linspace(0.5, 2.0, 7), np.linspace(0.1, 3.0, 7)
    for a, b in zip(evaluate_eos(rho, u, sg), evaluate_eos(rho, u, ig), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-15)


def test_stiffened_gas_bad_parameters():
    with pytest.raises(ConfigError, match="required for eos = 'stiffened_gas'"):
        material_from_dict("sg", {"eos": "stiffened_gas", "gamma": GAMMA, "rho0": 1.0})
    with pytest.raises(ConfigError, match="gamma > 1"):
        material_from_dict("sg", {"eos": "stiffened_gas", "gamma": 1.0, "p_inf": 1.0, "rho0": 1.0})
    with pytest.raises(ConfigError, match=">= 0"):
        material_from_dict("sg", {"eos": "stiffened_gas", "gamma": GAMMA, "p_inf": -1.0, "rho0": 1.0})
