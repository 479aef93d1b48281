"""Test configuration: one float64 Taichi runtime for the whole session, on the CPU.

``TAISPH_TEST_ARCH=gpu`` (or cuda, vulkan, metal) runs the same tests on a GPU backend instead
(``benchmarks/gpu_check.sh``); CI and the README's test command use the CPU.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

import taisph.runtime as runtime

runtime.init(arch=os.environ.get("TAISPH_TEST_ARCH", "cpu"), precision="f64")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="module")
def table_cache(tmp_path_factory):
    """A fresh taisph cache directory (``$TAISPH_CACHE``: converted EOS tables, planet profiles) per test module."""
    d = tmp_path_factory.mktemp("taisph_cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TAISPH_CACHE", str(d))
        yield d
