"""Interaction counts of a dual-tree (cell-cell, mutual) walk on TreeGravity's own tree, against its group walk.

    PYTHONPATH=. python benchmarks/dual_tree_counts.py N ICS [THETA [LEAF]]

A measurement for choosing the next gravity solver (benchmarks/README.md, tenth gravity round), not a solver:
it counts interactions and sums nothing.  The tree is TreeGravity's binary radix tree (DFS rows: the children
of row r are r + 1 and skip[r + 1]), built on the particles of ``bench_gravity.py --peer`` (ICS plummer or
uniform, h = 1.2 mean spacings).  The walk is Dehnen's (2000, ApJ 536, L39; 2002, J. Comput. Phys. 179, 27):
interact(A, B) for the pair (root, root), where

- A = B: a cell of at most LEAF particles sums its own pairs, n(n - 1)/2, once each; a larger cell passes on
  its three child pairs (c1, c1), (c2, c2), (c1, c2);
- A and B well separated, |com_A - com_B| THETA > r_A + r_B (r: the radius about the com that TreeGravity
  stores, W_RAD), and their boxes, inflated by h_max(A) + h_max(B), disjoint (no pair within the kernel
  support: the softening guarantee): one mutual M2L, which gives both cells' local expansions;
- otherwise, two cells of at most LEAF particles: a mutual leaf-leaf block of n_A n_B pairs, each pair
  summed once for both particles; else the cell with the larger r (a cell of one particle is never split)
  is split.

The same criterion with THETA = local_ratio * theta (0.57, the default) is the one TreeGravity's local
expansions converge under, so the M2L order and accuracy are those of the present solver.  Prints one JSON
line: pair evaluations per particle (each mutual pair counted once), mutual M2L per particle, leaf-leaf
blocks and cell pairs looked at (visits) per particle, and the group walk's own counts on the same
particles (TreeGravity.interactions(), local_interactions()).  The walk checks that its pairs and the pairs
its M2L stand for are all n(n - 1)/2 pairs, each once.  Pure Python over cells: 1-3 minutes at N = 1e5.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
with contextlib.redirect_stdout(sys.stderr):
    import taisph.runtime as runtime

    runtime.init("cpu", "f64", threads=int(os.environ.get("THREADS", "2")))
    import bench_gravity as bg

    from taisph.gravity import TreeGravity, tree


def counts(wnode: np.ndarray, skip: np.ndarray, theta: float, leaf: int) -> dict:
    """Pair evaluations, mutual M2L and leaf-leaf blocks of the dual-tree walk over the DFS rows."""
    n_rows = len(skip)
    cnt = (skip - np.arange(n_rows) + 1) // 2
    com = wnode[:, tree.W_COM:tree.W_COM + 3]
    rad = wnode[:, tree.W_RAD]
    hmax = wnode[:, tree.W_HMAX]
    lo = wnode[:, tree.W_BOX:tree.W_BOX + 3]
    hi = wnode[:, tree.W_BOX + 3:tree.W_BOX + 6]
    pairs = 0
    m2l = 0
    blocks = 0
    covered = 0                               # particle pairs an M2L stands for
    visits = 0                                # cell pairs looked at
    stack = [(0, 0)]
    while stack:
        a, b = stack.pop()
        visits += 1
        if a == b:
            if cnt[a] <= leaf:
                pairs += int(cnt[a] * (cnt[a] - 1) // 2)
                blocks += 1
            else:
                c1, c2 = a + 1, skip[a + 1]
                stack += [(c1, c1), (c2, c2), (c1, c2)]
            continue
        d = com[a] - com[b]
        if float(d @ d) * theta * theta > (rad[a] + rad[b]) ** 2:
            s = hmax[a] + hmax[b]
            if np.any(lo[a] > hi[b] + s) or np.any(hi[a] < lo[b] - s):
                m2l += 1
                covered += int(cnt[a] * cnt[b])
                continue
        if cnt[a] <= leaf and cnt[b] <= leaf:
            pairs += int(cnt[a] * cnt[b])
            blocks += 1
            continue
        if cnt[b] > 1 and (cnt[a] <= 1 or rad[b] > rad[a]):
            a, b = b, a
        c1, c2 = a + 1, skip[a + 1]
        stack += [(c1, b), (c2, b)]
    n = int(cnt[0])
    assert pairs + covered == n * (n - 1) // 2, "the walk must account for every pair exactly once"
    return {"pairs": pairs, "m2l": m2l, "blocks": blocks, "visits": visits}


def main() -> None:
    n, ics = int(float(sys.argv[1])), sys.argv[2]
    theta = float(sys.argv[3]) if len(sys.argv) > 3 else 0.57
    leaf = int(sys.argv[4]) if len(sys.argv) > 4 else 4
    x, m, h, _, _ = bg.tuning_particles(n, ics)
    tg = TreeGravity(n, G=1.0)
    tg.build(x, m, h)
    tg.walk(np.zeros((n, 3)), np.zeros(n))
    rows = 2 * n - 1
    c = counts(tg._wnode.to_numpy()[:rows], tg._skip.to_numpy()[:rows], theta, leaf)
    mult, pair = tg.interactions()
    print(json.dumps({"N": n, "ics": ics, "theta": theta, "leaf": leaf,
                      "dual_pairs_per_particle": round(c["pairs"] / n, 1),
                      "dual_m2l_per_particle": round(c["m2l"] / n, 2),
                      "dual_leaf_blocks_per_particle": round(c["blocks"] / n, 2),
                      "dual_visits_per_particle": round(c["visits"] / n, 2),
                      "group_walk_pairs_per_particle": round(pair / n, 1),
                      "group_walk_multipoles_per_particle": round(mult / n, 1),
                      "group_walk_kernel_pairs_per_particle": round(tg.softened_pairs() / n, 1),
                      "group_walk_local_terms_per_particle": round(tg.local_interactions() / n, 2)}))


if __name__ == "__main__":
    main()
