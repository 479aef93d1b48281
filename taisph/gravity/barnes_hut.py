"""TreeGravity: Barnes-Hut self-gravity with a parallel binary radix tree, a group walk and refit-only updates."""

from __future__ import annotations

import math

import numpy as np
import taichi as ti

from taisph import runtime
from taisph.errors import ConfigError, TaisphError
from taisph.gravity import morton, tree
from taisph.gravity._common import as_output, check_common, prepare_inputs, resolve_n

THETA = 0.6          # default opening angle (group walk: error <= pytreegrav's at theta = 0.5)
GROUP_SIZE = 48      # at most this many particles per walk group (bucket); 32 until 2026-12-23:
#                      48 is 1-15 % faster at 6.6e3-1e6 particles at equal or lower error (benchmarks/README.md)
LEAF_SIZE = 4        # an opened node with at most this many particles is summed pair by pair
INTERACTION_PRECISION = "f64"  # arithmetic of the walk's interactions, one of INTERACTION_PRECISIONS (see TreeGravity)
INTERACTION_PRECISIONS = ("f64", "f32")
LOCAL_RATIO = 0.95   # local-expansion opening angle theta_L = LOCAL_RATIO x theta (0: no local expansions)
THETA_L_MAX = 0.7    # ... at most this (the expansion converges for theta_L < 1)
SKIN = 0.5
# A fresh build at every call by default: a refit keeps the accuracy bound, but the forces then depend on
# when the tree was last built, which a run resumed from its checkpoint does not reproduce (a resumed
# self-gravitating run differed from the straight one at the 1e-3 level of the energy error). Runs that do
# not need bit-exact restarts may pass rebuild_interval > 1 (e.g. 8: the build is 1-10 % of a force
# evaluation, a refit a third of that).
REBUILD_INTERVAL = 1
# Walk scratch: the buckets are split into at most this many chunks (the parallel iterations of the walk;
# on the CPU a few hundred balance the threads), each with LIST_CAP rows of interaction list.  On CUDA every
# bucket is its own chunk (one GPU thread per bucket) with a shorter list.
CPU_CHUNKS = 128
LIST_CAP = (512, 1024)         # multipole and particle entries of one chunk's list (CPU)
CUDA_LIST_CAP = (64, 128)
LOCAL_CAP = 256                # a local expansion's M2L terms are summed in blocks of this many (CPU)
CUDA_LOCAL_CAP = 32
LOCAL_STORE = 32               # local-list rows per particle to start with (grown when a walk needs more)
SUPER_SIZE = 512     # particles per super-bucket (the first walk level; at least group_size)
SUB_SIZE = 8         # kernel softening: the kernel pairs of a bucket are split again per sub-group of this many of
#                      its particles into Newtonian and kernel pairs (tree._flush; 8, 16 and 32 within the noise)
PEND_RADIUS = 1.0    # a node the super-bucket cannot expand is left to its buckets once r_node <= this x r_S
PEND_CAP = 1024                # pending ranges of one chunk (CPU); a walk that needs more leaves the rest
CUDA_PEND_CAP = 64             # of the tree to its buckets


class TreeGravity:
    """Softened self-gravity (3-D) by a Barnes & Hut (1986) tree walk with monopole + quadrupole nodes.

    :meth:`build` makes the tree in parallel: bounding box -> 63-bit Morton keys -> parallel sort -> binary
    radix tree (Karras 2012) -> depth-first row order and skip pointers -> bottom-up refit of mass, centre of
    mass, bounding box, h_max and second moments -> walk groups (buckets: the largest nodes with at most
    ``group_size`` particles).  :meth:`compute` refits the last tree instead (same topology, nodes recomputed
    from the new particles) while n is unchanged, no particle moved more than ``skin`` mean spacings since
    the build and fewer than ``rebuild_interval`` calls passed; see :meth:`update`.

    The walk goes once per bucket (Barnes 1990's grouping; pytreegrav and Bonsai do the same): a node is a
    multipole for the whole bucket when the distance from its com to the bucket's box exceeds
    l/theta + |com - centre| and the bucket's box is disjoint from the node's box inflated by
    h_max(bucket) + h_max(node) (kernel softening: every pair beyond 2 h_ij, where the Newtonian multipole is
    exact in the softening); l is the side of the octree (Morton) cell holding the node, at least its
    longest bbox side, centre the bbox centre.  An opened node with at most ``leaf_size`` particles is summed
    pair by pair.  The walk runs in two phases (as GPU tree codes do, e.g. Bonsai: Bedorf, Gaburov &
    Portegies Zwart 2012, J. Comput. Phys.): the walk of a bucket only writes an interaction list (accepted
    nodes' com, mass and second moment; the particles of opened leaves), by columns into per-chunk
    scratch; then every particle of the bucket sums that list in registers, in branch-free loops the
    compiler vectorises (SIMD).  With kernel softening the list's particles are first split, per bucket and
    again per sub-group of ``sub_size`` (SUB_SIZE) of its particles, into those beyond the kernel's support
    of the whole group, summed as Newtonian pairs, and the rest, summed with the kernel
    (:func:`tree._flush`); :meth:`softened_pairs` counts the latter.

    Far nodes do not go into the lists but into *local expansions* (the cell-cell part of a dual-tree walk /
    fast multipole method: Dehnen 2000, ApJ 536, L39; Dehnen 2002, J. Comput. Phys. 179, 27): a node with
    |com - c| theta_L > r_node + r_group (c the centre of the group's box, r_group its half diagonal,
    r_node the node's radius about its com; theta_L = min(local_ratio x theta, THETA_L_MAX)) and outside the
    softening support of the whole group adds its monopole and quadrupole field, as a Taylor series about c
    (acceleration to fourth order in the offset), to one expansion per group, evaluated by each particle in
    O(1).  The walk has two levels: a super-bucket (the largest nodes with at most SUPER_SIZE particles)
    collects its far field into its expansion and leaves the rest of the tree, as a list of row ranges, to
    its buckets, which walk only those (see :func:`tree.walk_kernel`).  ``local_ratio = 0`` turns the
    expansions off (the single-level group walk).  :meth:`interactions` counts the multipole and pair
    interactions of the last walk, :meth:`local_interactions` the node-to-expansion terms.  ``theta = 0``
    opens every node (exact direct summation); ``group_size = 1`` is the classical per-particle walk.  Softening as in
    :class:`taisph.gravity.DirectGravity`.  Only the first ``n`` entries of the arrays are used; ``capacity``
    bounds n and sizes the internal arrays.
    Defaults (theta, group_size, leaf_size, local_ratio) = (0.6, 48, 4, 0.95): RMS force error below
    pytreegrav's at theta = 0.5 on the same particles (benchmarks/README.md).

    ``interaction_precision`` is the arithmetic of the walk's interactions, its lists with their sums and
    the local expansions: "f64" (default; for theta = 0 the direct sum to round-off, and a pair's two forces
    opposite to round-off) or "f32" (with an f32 runtime always f32).  The tree, the walk's decisions and the
    accumulated forces stay in the runtime's precision.  In f32 every list entry and every expansion offset
    is relative to its group's centre, in units of the root box's largest side, with masses in units of the
    root's mass (see :func:`tree._units`), so that f32 holds SI planets without overflow; the interactions
    are then summed in single precision, as SWIFT and PKDGRAV3 sum theirs.  The round-off (at most 3e-7 of
    the largest force at 1e5 and 1e6 particles, Plummer sphere and uniform ball; ~1e-6 on clumped sets) is
    far below the tree's truncation error (RMS 3e-4 ... 1e-3 at the defaults, equal to its third digit), and
    the list sums run on twice the SIMD lanes: a 1e5-particle walk takes 10-25 % less CPU time
    (benchmarks/README.md, ninth gravity round).  Momentum is then conserved only to that round-off (a
    two-body orbit's centre of mass moves by ~5e-7 of the orbit, against 1e-12 in f64), which is why f64
    stays the default.
    """

    def __init__(self, capacity: int, theta: float = THETA, G: float = 6.674e-11, quadrupole: bool = True,
                 softening: str = "kernel", eps: float = 0.0, leaf_size: int = LEAF_SIZE,
                 group_size: int = GROUP_SIZE, skin: float = SKIN, rebuild_interval: int = REBUILD_INTERVAL,
                 local_ratio: float = LOCAL_RATIO, interaction_precision: str = INTERACTION_PRECISION) -> None:
        self.mode = check_common(capacity, G, softening, eps)
        if interaction_precision not in INTERACTION_PRECISIONS:
            raise ConfigError(None, "gravity.interaction_precision", interaction_precision,
                              "must be one of " + ", ".join(f'"{v}"' for v in INTERACTION_PRECISIONS))
        if not (math.isfinite(theta) and theta >= 0.0):
            raise ConfigError(None, "gravity.theta", theta, "opening angle must be finite and >= 0")
        if not isinstance(leaf_size, (int, np.integer)) or leaf_size < 1:
            raise ConfigError(None, "gravity.leaf_size", leaf_size, "must be an integer >= 1")
        if not (math.isfinite(skin) and skin >= 0.0):
            raise ConfigError(None, "gravity.skin", skin, "must be a finite number >= 0")
        if not isinstance(rebuild_interval, (int, np.integer)) or rebuild_interval < 1:
            raise ConfigError(None, "gravity.rebuild_interval", rebuild_interval, "must be an integer >= 1")
        if not isinstance(group_size, (int, np.integer)) or group_size < 1:
            raise ConfigError(None, "gravity.group_size", group_size, "must be an integer >= 1")
        if not (math.isfinite(local_ratio) and local_ratio >= 0.0):
            raise ConfigError(None, "gravity.local_ratio", local_ratio, "must be a finite number >= 0")
        self.local_ratio = float(local_ratio)
        self.group_size = int(group_size)
        self.skin = float(skin)
        self.rebuild_interval = int(rebuild_interval)
        self.capacity = int(capacity)
        self.theta = float(theta)
        self.G = float(G)
        self.quadrupole = bool(quadrupole)
        self.softening = softening
        self.eps = float(eps)
        self.leaf_size = int(leaf_size)
        self.sub_size = SUB_SIZE           # particles per sub-group of the pair-list split (tree._flush)
        real = runtime.current().real
        self.interaction_precision = interaction_precision if real == ti.f64 else "f32"
        self._sum_dt = ti.f64 if self.interaction_precision == "f64" else ti.f32
        cap = self.capacity
        ni = max(cap - 1, 1)
        self._bb = ti.ndarray(real, shape=(6,))
        self._code = ti.ndarray(ti.i64, shape=(cap,))
        self._perm = ti.ndarray(ti.i32, shape=(cap,))
        self._xs = ti.ndarray(real, shape=(cap, 3))
        self._ms = ti.ndarray(real, shape=(cap,))
        self._hs = ti.ndarray(real, shape=(cap,))
        self._child = ti.ndarray(ti.i32, shape=(ni, 2))
        self._rng = ti.ndarray(ti.i32, shape=(ni, 2))
        self._counter = ti.ndarray(ti.i32, shape=(ni,))
        self._plen = ti.ndarray(ti.i32, shape=(ni,))
        self._parent = ti.ndarray(ti.i32, shape=(2 * cap - 1,))
        self._pre = ti.ndarray(ti.i32, shape=(2 * cap - 1,))
        self._skip = ti.ndarray(ti.i32, shape=(2 * cap - 1,))
        self._lo_row = ti.ndarray(ti.i32, shape=(2 * cap - 1,))
        self._wnode = ti.ndarray(real, shape=(2 * cap - 1, tree.W_COLS))
        self._wmom = ti.ndarray(real, shape=(2 * cap - 1, 6))
        self._bstart = ti.ndarray(ti.i32, shape=(cap,))
        self._brow = ti.ndarray(ti.i32, shape=(cap,))
        self._bfirst = ti.ndarray(ti.i32, shape=(cap,))
        self._sbrow = ti.ndarray(ti.i32, shape=(cap,))
        self._sbfirst = ti.ndarray(ti.i32, shape=(cap,))
        self._sbb = ti.ndarray(ti.i32, shape=(cap + 1,))
        self._nsb = 0
        self._pend = None
        self._nbuf = ti.ndarray(ti.i32, shape=(2,))   # numbers of buckets and super-buckets
        self._nb = 0
        self._nchunk = 0
        self._mlist = None
        self._plist = None
        self._stats = None
        self._lrow = None              # the walk's local lists (DFS rows in linked blocks), for tree.local_kernel
        self._lnext = None
        self._lpool = ti.ndarray(ti.i32, shape=(1,))
        self._lcount_s = None
        self._lcount_b = None
        self._eblock = ti.ndarray(real, shape=((cap + tree.ENERGY_BLOCK - 1) // tree.ENERGY_BLOCK,))
        self._asort = ti.ndarray(real, shape=(cap, 4))
        self._energy = ti.ndarray(real, shape=(1,))
        self._xref = ti.ndarray(real, shape=(cap, 3))
        self._disp2 = ti.ndarray(real, shape=(1,))
        self._n: int | None = None
        self._skin2 = 0.0                  # squared skin length of the current topology
        self._refits = 0                   # refits since the last full build
        self.builds = 0                    # counters of full builds and refits (diagnostics, benchmarks)
        self.refits = 0
        self._last_energy: float | None = 0.0
        self._with_pot = True              # whether the last walk computed the potential

    @property
    def theta_local(self) -> float:
        """Opening angle of the local expansions: min(local_ratio x theta, THETA_L_MAX)."""
        return min(self.local_ratio * self.theta, THETA_L_MAX)

    # -- public ---------------------------------------------------------------------------------------

    def compute(self, x, m, h, acc, pot=None, n: int | None = None) -> None:
        """Overwrite acc[:n] (N,3) and pot[:n] (N,) with the gravitational acceleration and potential.

        x (N,3), m (N,), h (N,) smoothing lengths (ignored, may be None, for ``softening="plummer"``).
        ``pot=None``: the acceleration only, 3-10 % less CPU time (benchmarks/README.md, twelfth gravity round).
        """
        self.update(x, m, h, n)
        self.walk(acc, pot)

    def potential_energy(self) -> float:
        """W = 1/2 sum_i m_i pot_i of the last compute (which must have computed the potential)."""
        if not self._with_pot:
            raise TaisphError("gravity: potential_energy() after a walk without the potential (pot=None)")
        if self._last_energy is None:
            self._last_energy = float(self._energy.to_numpy()[0])
        return self._last_energy

    # -- the two stages (separate for benchmarks) ----------------------------------------------------

    def update(self, x, m, h, n: int | None = None) -> bool:
        """Refit the last tree to new x, m, h if allowed, else :meth:`build`; True when it refitted.

        A refit keeps the topology (sorted order, radix tree, buckets) of the last full build and recomputes
        every node's mass, com, box, h_max, second moment and opening radius bottom-up from the new
        particles, so the walk stays a valid Barnes-Hut walk with the same guarantees (opening criterion on
        the true boxes, softening support, exact pairs) -- only less efficient as boxes grow and overlap.
        It is taken when n is unchanged, fewer than ``rebuild_interval - 1`` refits followed the last build,
        and no particle moved more than the skin (``skin`` x the mean spacing l_root n^(-1/3) of the last
        build, l_root the longest side of its bounding box) from its position at that build.
        """
        n_new = resolve_n(self.capacity, x, n)
        if (self._n is None or n_new != self._n or n_new < 2 or self._refits + 1 >= self.rebuild_interval):
            self.build(x, m, h, n)
            return False
        n, x, m, h = prepare_inputs(self.capacity, self.mode, x, m, h, n)
        tree.regather_kernel(x, m, h, n, self.mode, self._perm, self._pre, self._counter, self._xref, self._xs,
                             self._ms, self._hs, self._wnode, self._wmom, self._disp2)
        if float(self._disp2.to_numpy()[0]) > self._skin2:
            self.build(x, m, h, n)
            return False
        tree.refit_kernel(n, self._child, self._parent, self._counter, self._plen, self._bb, self._pre,
                          self._inv_theta(), self._wnode, self._wmom)
        self._refits += 1
        self.refits += 1
        return True

    def _inv_theta(self) -> float:
        return 1.0 / self.theta if self.theta > 0.0 else 1e30

    def build(self, x, m, h, n: int | None = None) -> int:
        """Build the tree of the first n particles from scratch; return n."""
        n, x, m, h = prepare_inputs(self.capacity, self.mode, x, m, h, n)
        self._n = n
        self._refits = 0
        self.builds += 1
        if n == 0:
            return n
        morton.bbox_kernel(x, n, self._bb)
        keys, values = morton.sort_fields(morton.sort_size(n, self.capacity))
        morton.morton_kernel(x, n, self._bb, keys, values)
        morton.sort_keys(keys, values, n)
        tree.gather_kernel(keys, values, x, m, h, n, self.mode, self._code, self._perm, self._xs,
                           self._ms, self._hs)
        tree.karras_kernel(self._code, n, self._child, self._rng, self._parent, self._counter, self._plen)
        if tree._is_cuda():
            tree.climb_preorder_kernel(n, self._child, self._parent, self._rng, self._pre)
        else:
            tree.preorder_kernel(n, self._child, self._rng, self._pre, self._bstart)     # bstart: scratch here
        tree.order_kernel(n, self._rng, self._xs, self._ms, self._hs, self._pre, self._skip, self._lo_row,
                          self._wnode, self._wmom)
        if n > 1:
            tree.refit_kernel(n, self._child, self._parent, self._counter, self._plen, self._bb, self._pre,
                              self._inv_theta(), self._wnode, self._wmom)
        tree.bucket_kernel(n, self.group_size, self._rng, self._parent, self._pre, self._bstart)
        self._nbuf.fill(0)
        tree.compact_buckets_kernel(n, self._bstart, self._brow, self._bfirst, self._nbuf, 0)
        ssize = max(SUPER_SIZE, self.group_size)
        tree.bucket_kernel(n, ssize, self._rng, self._parent, self._pre, self._bstart)
        tree.compact_buckets_kernel(n, self._bstart, self._sbrow, self._sbfirst, self._nbuf, 1)
        tree.nest_buckets_kernel(self._nbuf, self._bfirst, self._sbfirst, self._sbb)
        self._nb, self._nsb = (int(c) for c in self._nbuf.to_numpy())
        self._ensure_scratch(self._nsb)
        if self.rebuild_interval > 1 and n > 1:
            tree.copy_positions_kernel(n, self._xs, self._xref)
            bb = self._bb.to_numpy()
            spacing = float(np.max(bb[3:] - bb[:3])) / n ** (1.0 / 3.0)
            self._skin2 = (self.skin * spacing) ** 2
        return n

    def _ensure_scratch(self, nb: int) -> None:
        """Interaction-list scratch for the walk: nchunk chunks of (mcap, pcap) entries (grown, never shrunk)."""
        if tree._is_cuda():
            nchunk, (mcap, pcap), lcap, qcap = nb, CUDA_LIST_CAP, CUDA_LOCAL_CAP, CUDA_PEND_CAP
        else:
            nchunk, (mcap, pcap), lcap, qcap = min(nb, CPU_CHUNKS), LIST_CAP, LOCAL_CAP, PEND_CAP
        self._lcap, self._qcap = lcap, max(qcap, 2)
        self._nchunk = max(nchunk, 1)
        self._mcap, self._pcap = mcap, max(pcap, self.leaf_size)     # a whole leaf fits the particle list
        if self._mlist is None or self._mlist.shape[1] < self._nchunk * self._mcap:
            self._mlist = ti.ndarray(self._sum_dt, shape=(tree.M_COLS, self._nchunk * self._mcap))
        if self._plist is None or self._plist.shape[1] < self._nchunk * self._pcap:
            self._plist = ti.ndarray(self._sum_dt, shape=(tree.P_COLS, self._nchunk * self._pcap))
            self._pidx = ti.ndarray(ti.i32, shape=(self._nchunk * self._pcap,))
            self._slist = ti.ndarray(self._sum_dt, shape=(tree.P_COLS, 2 * self._nchunk * self._pcap))
            self._sidx = ti.ndarray(ti.i32, shape=(self._nchunk * self._pcap,))
        if self._pend is None or self._pend.shape[0] < self._nchunk * self._qcap:
            self._pend = ti.ndarray(ti.i32, shape=(self._nchunk * self._qcap, 2))
        if self._lcount_b is None or self._lcount_b.shape[0] < self._nb:
            self._lcount_b = ti.ndarray(ti.i32, shape=(max(self._nb, 1),))
        if self._lcount_s is None or self._lcount_s.shape[0] < nb:
            self._lcount_s = ti.ndarray(ti.i32, shape=(max(nb, 1),))
        self._grow_local_store(self._nchunk + -(-LOCAL_STORE * self._n // tree.LBLOCK))
        if self._stats is None or self._stats.shape[0] < self._nchunk:
            self._stats = ti.ndarray(ti.i64, shape=(self._nchunk, 4))

    def _grow_local_store(self, blocks: int) -> None:
        """Room for at least ``blocks`` blocks of tree.LBLOCK local-list rows (grown, never shrunk)."""
        if self._lnext is None or self._lnext.shape[0] < blocks:
            self._lnext = ti.ndarray(ti.i32, shape=(blocks,))
            self._lrow = ti.ndarray(ti.i32, shape=(blocks * tree.LBLOCK,))

    def walk(self, acc, pot=None) -> None:
        """Evaluate acceleration and potential of every particle on the tree of the last :meth:`build`;
        ``pot=None``: the acceleration only (the walk's potential terms compiled out, tree.walk_kernel)."""
        if self._n is None:
            raise TaisphError("gravity: walk() before build()")
        n = self._n
        acc = as_output(acc, "acc", n, 3)
        with_pot = pot is not None
        if with_pot:
            pot = as_output(pot, "pot", n)
        self._energy.fill(0.0)
        self._last_energy = None
        self._with_pot = with_pot
        if n == 0:
            return
        grain = 1 if tree._is_cuda() else tree.CPU_GRAIN
        while True:
            tree.walk_kernel(n, self._nsb, self._nchunk, self._mcap, self._pcap, self._xs, self._ms, self._hs,
                             self._brow, self._bfirst, self._sbrow, self._sbb, self._pend, self._qcap,
                             self.group_size, PEND_RADIUS, self._skip, self._lo_row, self._wnode, self._wmom,
                             self._mlist, self._plist, self._pidx, self._slist, self._sidx,
                             max(int(self.sub_size), 1), self._lrow, self._lnext, self._lpool, self._lcount_s,
                             self._lcount_b, self.theta_local, self.leaf_size, self.eps ** 2, self.mode,
                             self.quadrupole, self._asort, self._stats, grain, self._sum_dt, with_pot)
            n_local = self._stats.to_numpy()[:self._nchunk, 2]
            blocks = int(np.maximum(-(-n_local // tree.LBLOCK), 1).sum())     # the walk's need
            if blocks <= self._lnext.shape[0]:
                break
            self._grow_local_store(blocks + blocks // 4)   # rare: the lists did not fit; walk again
        if n_local.any():
            tree.local_kernel(self._nsb, self._nchunk, self._xs, self._brow, self._bfirst, self._sbrow, self._sbb,
                              self._skip, self._wnode, self._wmom, self._lrow, self._lnext, self._lcount_s,
                              self._lcount_b, self._lcap, self.eps ** 2, self.quadrupole, self._asort, grain,
                              self.eps == 0.0, self._sum_dt, with_pot)
        if with_pot:
            tree.scatter_kernel(n, self._ms, self._perm, self.G, self._asort, acc, pot, self._eblock, self._energy)
        else:
            tree.scatter_acc_kernel(n, self._perm, self.G, self._asort, acc)

    def interactions(self) -> tuple[int, int]:
        """(multipole, particle-pair) interactions of the last walk, summed over all particles (the self pair
        included in the pair count)."""
        if self._stats is None:
            return 0, 0
        st = self._stats.to_numpy()[:self._nchunk]
        return int(st[:, 0].sum()), int(st[:, 1].sum())

    def softened_pairs(self) -> int:
        """Pairs of the last walk summed with the softening kernel (the rest of :meth:`interactions`' pairs
        were outside the support of their sub-group and summed as Newtonian pairs; the self pairs included)."""
        if self._stats is None:
            return 0
        return int(self._stats.to_numpy()[:self._nchunk, 3].sum())

    def local_interactions(self) -> int:
        """Node-to-bucket local-expansion contributions (multipole-to-local translations) of the last walk."""
        if self._stats is None:
            return 0
        return int(self._stats.to_numpy()[:self._nchunk, 2].sum())

    # -- inspection ------------------------------------------------------------------------------------

    def tree_arrays(self) -> dict[str, np.ndarray]:
        """The last tree as numpy arrays (for tests and diagnostics).

        Sorted order: ``perm[k]`` is the original index of sorted particle k, ``code`` its Morton key,
        ``x_sorted``, ``m_sorted``, ``h_sorted``.  Radix-tree numbering: internal nodes 0..n-2 (root 0), leaf
        of sorted particle k is node n-1+k; ``child`` (n-1, 2) node ids, ``range`` (n-1, 2) sorted [lo, hi],
        ``parent`` (2n-1,), ``prefix`` (n-1,) common key-prefix length.  Internal-node data by node id:
        ``mass``, ``com``, ``bbox_min``, ``bbox_max``, ``h_max``, ``r_open``, ``second_moment``
        (n-1, 3, 3) I = sum m (x - com)(x - com)^T, ``quadrupole`` (n-1, 3, 3) traceless Q = 3 I - tr(I) 1.
        Walk layout: ``pre`` (2n-1,) DFS row of each node, ``skip`` (2n-1,) by row.  ``leaf_of`` (n,): per
        original particle, the node the walk treats as its leaf (the largest node holding it with at most
        ``leaf_size`` particles).
        """
        if self._n is None:
            raise TaisphError("gravity: tree_arrays() before build()")
        n = self._n
        ni = max(n - 1, 0)
        pre = self._pre.to_numpy()[:2 * n - 1]
        rows = pre[:ni]
        wnode = self._wnode.to_numpy()[rows]
        wbox = wnode[:, tree.W_BOX:tree.W_BOX + 6]
        wmom = self._wmom.to_numpy()[rows]
        out: dict[str, np.ndarray] = {
            "n": np.array(n),
            "perm": self._perm.to_numpy()[:n],
            "code": self._code.to_numpy()[:n],
            "x_sorted": self._xs.to_numpy()[:n],
            "m_sorted": self._ms.to_numpy()[:n],
            "h_sorted": self._hs.to_numpy()[:n],
            "child": self._child.to_numpy()[:ni],
            "range": self._rng.to_numpy()[:ni],
            "parent": self._parent.to_numpy()[:2 * n - 1],
            "prefix": self._plen.to_numpy()[:ni],
            "pre": pre,
            "skip": self._skip.to_numpy()[:2 * n - 1],
            "mass": wnode[:, tree.W_MASS],
            "com": wnode[:, tree.W_COM:tree.W_COM + 3],
            "bbox_min": wbox[:, :3],
            "bbox_max": wbox[:, 3:],
            "h_max": wnode[:, tree.W_HMAX],
            "r_open": np.sqrt(wnode[:, tree.W_ROPEN2]),
        }
        mom = np.empty((ni, 3, 3))
        for a in range(3):
            for b in range(3):
                mom[:, a, b] = wmom[:, tree.MOM_INDEX[a][b]]
        out["second_moment"] = mom
        out["quadrupole"] = 3.0 * mom - np.trace(mom, axis1=1, axis2=2)[:, None, None] * np.eye(3)
        out["leaf_of"] = self._leaf_of(out)
        return out

    def _leaf_of(self, t: dict[str, np.ndarray]) -> np.ndarray:
        n = int(t["n"])
        leaf = np.arange(n - 1, 2 * n - 1)                # sorted particle k -> its radix-tree leaf
        if n > 1:
            count = t["range"][:, 1] - t["range"][:, 0] + 1
            par = t["parent"][1:n - 1]                    # parents of internal nodes 1..n-2
            small = count <= self.leaf_size
            bucket = np.flatnonzero(small & np.concatenate(([True], ~small[par])))
            lo, hi = t["range"][bucket, 0], t["range"][bucket, 1]
            lens = hi - lo + 1
            idx = np.repeat(bucket, lens)
            pos = np.arange(lens.sum()) + np.repeat(lo - np.cumsum(lens) + lens, lens)
            leaf[pos] = idx
        out = np.empty(n, dtype=np.int64)
        out[t["perm"]] = leaf
        return out
