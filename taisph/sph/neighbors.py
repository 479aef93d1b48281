"""Neighbour search on a cell grid, rebuilt in parallel at every right-hand-side evaluation.

Algorithm (all Taichi kernels, O(N), no O(N²) anywhere):

1. bounding box and largest smoothing length by parallel reductions;
2. cell size = support radius of the largest pair, 2 h_max, so every neighbour of a particle lies in
   its own or one of the 3^d adjacent cells;
3. cell keys: the row-major index of the cell in the dense grid over the bounding box when that grid
   is small (≤ 8 N + 1024 cells), otherwise a spatial hash into a table of 2^k ≥ 2 N buckets (expanding
   debris clouds); with the hash, candidates are filtered by their true cell coordinates;
4. counting sort of particles by key (atomic counts, a blocked parallel prefix sum, atomic scatter),
   followed by an insertion sort inside each cell so the order, and hence every SPH sum, is
   deterministic;
5. a fixed-width neighbour list (``nbr[i, k]``, ``nnb[i]``) holding every j ≠ i with
   |r_i − r_j| < 2 h_ij, h_ij = (h_i + h_j)/2, which is symmetric in i and j.  When a particle has more
   neighbours than the list is wide, the list is widened and rebuilt.  An adjacent cell whose nearest
   point is farther from r_i than (h_i + h_max)(1 + skin) is not visited (about a quarter of the cells
   for equal h; the list is the same).

The cell order of ``sorted_index`` is also the permutation the simulation uses to reorder particle
arrays in memory for locality.
"""

import numpy as np
import taichi as ti

from taisph.runtime import numpy_dtype

_BIG = 1.0e300
_BLOCK = 1024
_NEIGH_OFFSETS = {1: 3, 2: 9, 3: 27}


def _offsets(dim: int) -> list[list[int]]:
    """The 3^d cell offsets in the order of their keys (axis 0 fastest, as :func:`_key_of` counts)."""
    out = [[]]
    for _ in range(dim):
        out = [[o] + rest for rest in out for o in (-1, 0, 1)]
    return out


def _is_shift(off) -> bool:
    """False for the own cell's offset (0, ..., 0)."""
    return any(o != 0 for o in off)


@ti.kernel
def _bbox_hmax(x: ti.types.ndarray(), h: ti.types.ndarray(), n: ti.i32, out: ti.types.ndarray(),
               dim: ti.template()):
    # kernel-scope scalars: Taichi turns the atomics into per-thread reductions (no contention)
    lo0, lo1, lo2 = _BIG, _BIG, _BIG
    hi0, hi1, hi2 = -_BIG, -_BIG, -_BIG
    hmax = 0.0
    for i in range(n):
        ti.atomic_min(lo0, x[i, 0])
        ti.atomic_max(hi0, x[i, 0])
        if ti.static(dim > 1):
            ti.atomic_min(lo1, x[i, 1])
            ti.atomic_max(hi1, x[i, 1])
        if ti.static(dim > 2):
            ti.atomic_min(lo2, x[i, 2])
            ti.atomic_max(hi2, x[i, 2])
        ti.atomic_max(hmax, h[i])
    out[0, 0] = lo0
    out[1, 0] = hi0
    if ti.static(dim > 1):
        out[0, 1] = lo1
        out[1, 1] = hi1
    if ti.static(dim > 2):
        out[0, 2] = lo2
        out[1, 2] = hi2
    out[2, 0] = hmax


@ti.func
def _cell_coord(x: ti.template(), i, lo: ti.template(), inv_cell, dim: ti.template()):
    c = ti.Vector([0] * dim, dt=ti.i64)
    for a in ti.static(range(dim)):
        c[a] = ti.cast(ti.floor((x[i, a] - lo[a]) * inv_cell), ti.i64)
    return c


@ti.func
def _key_of(c, dims: ti.template(), use_hash, table_size, dim: ti.template()):
    key = ti.i64(0)
    if use_hash:
        hsh = ti.u64(0)
        primes = ti.Vector([73856093, 19349663, 83492791], dt=ti.u64)
        for a in ti.static(range(dim)):
            hsh ^= ti.cast(c[a], ti.u64) * primes[a]
        key = ti.cast(hsh % ti.cast(table_size, ti.u64), ti.i64)
    else:
        key = c[dim - 1]
        for b in ti.static(range(dim - 1)):
            a = dim - 2 - b
            key = key * dims[a] + c[a]
    return key


@ti.kernel
def _assign_keys(x: ti.types.ndarray(), n: ti.i32, lo: ti.types.ndarray(), dims: ti.types.ndarray(),
                 inv_cell: float, use_hash: ti.i32, table_size: ti.i32, key: ti.types.ndarray(),
                 count: ti.types.ndarray(), dim: ti.template()):
    for c in range(table_size):
        count[c] = 0
    for i in range(n):
        cc = _cell_coord(x, i, lo, inv_cell, dim)
        k = ti.cast(_key_of(cc, dims, use_hash, table_size, dim), ti.i32)
        key[i] = k
        ti.atomic_add(count[k], 1)


@ti.kernel
def _exclusive_scan(count: ti.types.ndarray(), start: ti.types.ndarray(), block_sum: ti.types.ndarray(),
                    size: ti.i32):
    """start[c] = Σ_{c' < c} count[c'] as a blocked scan: parallel over blocks, serial across blocks."""
    nblocks = (size + _BLOCK - 1) // _BLOCK
    for b in range(nblocks):
        s = 0
        for k in range(_BLOCK):
            c = b * _BLOCK + k
            if c < size:
                s += count[c]
        block_sum[b] = s
    ti.loop_config(serialize=True)
    for b in range(nblocks):
        if b > 0:
            block_sum[b] += block_sum[b - 1]
    for b in range(nblocks):
        s = 0
        if b > 0:
            s = block_sum[b - 1]
        for k in range(_BLOCK):
            c = b * _BLOCK + k
            if c < size:
                start[c] = s
                s += count[c]


@ti.kernel
def _scatter(key: ti.types.ndarray(), n: ti.i32, start: ti.types.ndarray(), fill: ti.types.ndarray(),
             count: ti.types.ndarray(), sorted_index: ti.types.ndarray(), table_size: ti.i32,
             x: ti.types.ndarray(), h: ti.types.ndarray(), xs: ti.types.ndarray(), hs: ti.types.ndarray(),
             dim: ti.template()):
    for c in range(table_size):
        fill[c] = 0
    for i in range(n):
        k = key[i]
        slot = ti.atomic_add(fill[k], 1)
        sorted_index[start[k] + slot] = i
    # insertion sort inside each cell: deterministic order whatever the atomics did
    for c in range(table_size):
        s0 = start[c]
        cnt = count[c]
        for a in range(1, cnt):
            v = sorted_index[s0 + a]
            b = a - 1
            while b >= 0 and sorted_index[s0 + b] > v:
                sorted_index[s0 + b + 1] = sorted_index[s0 + b]
                b -= 1
            sorted_index[s0 + b + 1] = v
    # positions and smoothing lengths in cell order: the candidate loop reads them contiguously
    for r in range(n):
        j = sorted_index[r]
        for a in ti.static(range(dim)):
            xs[r, a] = x[j, a]
        hs[r] = h[j]


@ti.kernel
def _fill_neighbours(x: ti.types.ndarray(), h: ti.types.ndarray(), n: ti.i32, lo: ti.types.ndarray(),
                     dims: ti.types.ndarray(), inv_cell: float, use_hash: ti.i32, table_size: ti.i32,
                     start: ti.types.ndarray(), count: ti.types.ndarray(),
                     sorted_index: ti.types.ndarray(), xs: ti.types.ndarray(), hs: ti.types.ndarray(),
                     nbr: ti.types.ndarray(), nnb: ti.types.ndarray(),
                     max_count: ti.types.ndarray(), reach: float, hmax: float, dim: ti.template()) -> ti.i32:
    width = nbr.shape[1]
    most = 0
    for i in range(n):
        ci = _cell_coord(x, i, lo, inv_cell, dim)
        xi = ti.Vector([x[i, a] for a in ti.static(range(dim))])
        hi = h[i]
        # where i sits in its cell (cell units) and the farthest any neighbour of i can be, (h_i + h_max)
        # (1 + skin), in cell units squared, with a margin far above round-off (a cell is skipped only if
        # all of it is beyond that: the list is the same as without the test)
        frac = ti.Vector([(xi[a] - lo[a]) * inv_cell - ti.cast(ci[a], float) for a in ti.static(range(dim))])
        lim = (hi + hmax) * reach * inv_cell
        lim2 = lim * lim * (1.0 + 1e-9) + 1e-12
        k_out = 0
        for off in ti.static(_offsets(dim)):   # in cell-key order: j ascending once x is cell-sorted
            cj = ci + ti.Vector(off, dt=ti.i64)
            inside = True
            if not use_hash:
                for a in ti.static(range(dim)):
                    if cj[a] < 0 or cj[a] >= dims[a]:
                        inside = False
            if ti.static(_is_shift(off)):
                # a neighbour cell is skipped when its nearest point is beyond the farthest neighbour
                gap2 = 0.0
                for a in ti.static(range(dim)):
                    if ti.static(off[a] == 1):
                        gap2 += (1.0 - frac[a]) * (1.0 - frac[a])
                    elif ti.static(off[a] == -1):
                        gap2 += frac[a] * frac[a]
                if gap2 > lim2:
                    inside = False
            if inside:
                key = ti.cast(_key_of(cj, dims, use_hash, table_size, dim), ti.i32)
                s0 = start[key]
                for q in range(count[key]):
                    r = s0 + q
                    r2 = 0.0
                    for a in ti.static(range(dim)):
                        d = xi[a] - xs[r, a]
                        r2 += d * d
                    hij = (hi + hs[r]) * reach  # support 2 h_ij = h_i + h_j, times (1 + skin)
                    if r2 < hij * hij:
                        j = sorted_index[r]
                        same_cell = j != i
                        if use_hash and same_cell:
                            cjj = _cell_coord(xs, r, lo, inv_cell, dim)
                            for a in ti.static(range(dim)):
                                if cjj[a] != cj[a]:
                                    same_cell = False
                        if same_cell:
                            if k_out < width:
                                nbr[i, k_out] = j
                            k_out += 1
        nnb[i] = k_out
        ti.atomic_max(most, k_out)
        # ascending j: the order of every SPH sum is then independent of when the list was built
        cnt = ti.min(k_out, width)
        for a in range(1, cnt):
            val = nbr[i, a]
            b = a - 1
            while b >= 0 and nbr[i, b] > val:
                nbr[i, b + 1] = nbr[i, b]
                b -= 1
            nbr[i, b + 1] = val
    max_count[0] = most
    return most


@ti.kernel
def _save_reference(x: ti.types.ndarray(), h: ti.types.ndarray(), n: ti.i32, x_ref: ti.types.ndarray(),
                    h_ref: ti.types.ndarray(), dim: ti.template()) -> float:
    hmin = 1e300
    for i in range(n):
        for a in ti.static(range(dim)):
            x_ref[i, a] = x[i, a]
        h_ref[i] = h[i]
        ti.atomic_min(hmin, h[i])
    return hmin


@ti.kernel
def _drift(x: ti.types.ndarray(), h: ti.types.ndarray(), n: ti.i32, x_ref: ti.types.ndarray(),
           h_ref: ti.types.ndarray(), out: ti.types.ndarray(), dim: ti.template()):
    """out[0] = largest displacement since the build, out[1] = largest growth factor h/h_ref."""
    dmax = 0.0
    gmax = 0.0
    for i in range(n):
        d2 = 0.0
        for a in ti.static(range(dim)):
            d2 += (x[i, a] - x_ref[i, a]) ** 2
        ti.atomic_max(dmax, ti.sqrt(d2))
        ti.atomic_max(gmax, h[i] / h_ref[i])
    out[0] = dmax
    out[1] = gmax


class NeighbourGrid:
    """Cell grid and neighbour list for up to ``capacity`` particles in ``dim`` dimensions.

    After :meth:`build`, ``nbr[i, :nnb[i]]`` lists the neighbours of particle i (deterministic order)
    and ``sorted_index`` the particles in cell order.
    """

    def __init__(self, capacity: int, dim: int, width: int | None = None, skin: float = 0.0) -> None:
        self.capacity = int(capacity)
        self.dim = int(dim)
        self.skin = float(skin)
        self.valid = False
        self._x_ref = ti.ndarray(float, shape=(self.capacity, self.dim))
        self._h_ref = ti.ndarray(float, shape=(self.capacity,))
        self._h_min_ref = 0.0
        self._drift_buf = ti.ndarray(float, shape=(2,))
        self.width = int(width or {1: 16, 2: 48, 3: 112}[self.dim])
        self.table_size = 0
        self.key = ti.ndarray(ti.i32, shape=(self.capacity,))
        self.sorted_index = ti.ndarray(ti.i32, shape=(self.capacity,))
        self.nnb = ti.ndarray(ti.i32, shape=(self.capacity,))
        self.nbr = ti.ndarray(ti.i32, shape=(self.capacity, self.width))
        self._xs = ti.ndarray(float, shape=(self.capacity, self.dim))   # x and h in cell order
        self._hs = ti.ndarray(float, shape=(self.capacity,))
        self._bbox = ti.ndarray(float, shape=(3, max(self.dim, 1)))
        self._lo = ti.ndarray(float, shape=(self.dim,))
        self._dims = ti.ndarray(ti.i64, shape=(self.dim,))
        self._max_count = ti.ndarray(ti.i32, shape=(1,))
        self._alloc_table(2 * self.capacity + 1024)
        self.builds = 0
        self.used_hash = False

    def _alloc_table(self, size: int) -> None:
        if size <= self.table_size:
            return
        self.table_size = int(size)
        self.count = ti.ndarray(ti.i32, shape=(self.table_size,))
        self.start = ti.ndarray(ti.i32, shape=(self.table_size,))
        self.fill = ti.ndarray(ti.i32, shape=(self.table_size,))
        self._block_sum = ti.ndarray(ti.i32, shape=((self.table_size + _BLOCK - 1) // _BLOCK,))

    def build(self, x, h, n: int) -> None:
        """Build the grid and the neighbour list for the first n particles of x (n, dim) and h (n,)."""
        dim = self.dim
        _bbox_hmax(x, h, n, self._bbox, dim)
        bb = self._bbox.to_numpy()
        lo, hi, hmax = bb[0, :dim], bb[1, :dim], bb[2, 0]
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.isfinite(hmax) and hmax > 0):
            raise FloatingPointError("neighbour search: non-finite positions or smoothing lengths")
        reach = 1.0 + self.skin
        cell = 2.0 * hmax * reach * (1.0 + 1e-12)
        dims = np.floor((hi - lo) / cell).astype(np.int64) + 1
        ncells = float(np.prod(dims.astype(np.float64)))
        use_hash = ncells > 8 * n + 1024
        if use_hash:
            size = 1 << int(np.ceil(np.log2(max(2 * n, 2))))
        else:
            size = int(ncells)
        self._alloc_table(size)
        self.used_hash = bool(use_hash)
        self._lo.from_numpy(lo.astype(numpy_dtype(self._lo)))
        self._dims.from_numpy(dims)
        inv_cell = 1.0 / cell
        _assign_keys(x, n, self._lo, self._dims, inv_cell, int(use_hash), size, self.key, self.count, dim)
        _exclusive_scan(self.count, self.start, self._block_sum, size)
        _scatter(self.key, n, self.start, self.fill, self.count, self.sorted_index, size, x, h, self._xs,
                 self._hs, dim)
        while True:
            most = _fill_neighbours(x, h, n, self._lo, self._dims, inv_cell, int(use_hash), size,
                                    self.start, self.count, self.sorted_index, self._xs, self._hs,
                                    self.nbr, self.nnb,
                                    self._max_count, reach, float(hmax), dim)
            if most <= self.width:
                break
            self.width = int(most * 1.25) + 4
            self.nbr = ti.ndarray(ti.i32, shape=(self.capacity, self.width))
        self.builds += 1
        if self.skin > 0.0:
            self._h_min_ref = _save_reference(x, h, n, self._x_ref, self._h_ref, dim)
        self.valid = True

    def still_valid(self, x, h, n: int) -> bool:
        """True if the list built with a skin still holds every pair with r < 2 h_ij.

        A pair within the support now was within (1 + skin)(h_i + h_j) at the build if the largest
        displacement d and the largest growth g of h since then satisfy d < (1 + skin − g) h_min,ref
        (both particles may have moved by d)."""
        if not self.valid or self.skin <= 0.0:
            return False
        _drift(x, h, n, self._x_ref, self._h_ref, self._drift_buf, self.dim)
        d, g = self._drift_buf.to_numpy()
        return bool(d < (1.0 + self.skin - g) * self._h_min_ref)

    def invalidate(self) -> None:
        self.valid = False

    def reference(self, n: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The positions and smoothing lengths of the last build of a list kept with a skin (None if the next
        call builds anyway): :meth:`build` on them gives this list again, in the same order, which a run
        restored from a checkpoint needs to sum its pairs in the order the uninterrupted run does."""
        if not self.valid or self.skin <= 0.0:
            return None
        return self._x_ref.to_numpy()[:n].copy(), self._h_ref.to_numpy()[:n].copy()

    def neighbour_lists(self, n: int) -> list[np.ndarray]:
        """Neighbour lists as numpy arrays (for tests and analysis; not for the hot loop)."""
        nnb = self.nnb.to_numpy()[:n]
        nbr = self.nbr.to_numpy()[:n]
        return [nbr[i, : nnb[i]].copy() for i in range(n)]
