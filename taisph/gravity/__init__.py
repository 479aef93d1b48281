"""Self-gravity (3-D): Barnes-Hut tree and direct summation on one interface.

``TreeGravity`` builds a binary radix tree over Morton-sorted particles (refitting it on the old topology
while particles move little) and walks it once per bucket of particles with monopole + quadrupole nodes;
``DirectGravity`` sums all pairs.  Both use either cubic-spline kernel softening (support 2 h_ij,
h_ij = (h_i + h_j)/2, Newtonian beyond) or a Plummer length ``eps``, and both overwrite ``acc`` (N, 3) and
``pot`` (N,) of the first ``n`` particles (``pot=None``: the acceleration only, which the tree computes with
3-10 % less work).  This module knows nothing about SPH: it takes positions, masses and smoothing lengths.
"""

from __future__ import annotations

from taisph.errors import ConfigError
from taisph.gravity.barnes_hut import TreeGravity
from taisph.gravity.direct import DirectGravity

__all__ = ["TreeGravity", "DirectGravity", "gravity_solver"]

_TREE_ONLY = ("theta", "quadrupole", "leaf_size", "group_size", "skin", "rebuild_interval",
              "interaction_precision")


def gravity_solver(method: str, capacity: int, **kwargs) -> TreeGravity | DirectGravity:
    """A gravity solver by name: ``"tree"`` (TreeGravity) or ``"direct"`` (DirectGravity).

    Keyword arguments go to the constructor; the tree-only ones (theta, quadrupole, leaf_size, group_size,
    skin, rebuild_interval, interaction_precision) are ignored for ``"direct"`` so that a scenario can switch
    method without other edits.
    """
    if method == "tree":
        return TreeGravity(capacity, **kwargs)
    if method == "direct":
        return DirectGravity(capacity, **{k: v for k, v in kwargs.items() if k not in _TREE_ONLY})
    raise ConfigError(None, "gravity.method", method, "must be 'tree' or 'direct'")
