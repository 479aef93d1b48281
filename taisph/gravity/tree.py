"""Kernels of the Barnes-Hut tree: binary radix tree (Karras 2012), bottom-up refit, tree walk.

Radix-tree numbering (Karras), for n sorted particles: internal nodes 0 .. n-2 (root 0), the leaf of sorted
particle k is node n-1+k (for n = 1 the single leaf is the root, node 0).  Every node covers a contiguous
range [lo, hi] of the sorted particles.

Node data are stored in depth-first pre-order ("DFS rows"): node v lives in row pre[v] of the tables, the
left child of an internal node is the next row, and the subtree of the node in row p spans the rows
p .. p + 2 count - 2, so ``skip[p] = p + 2 count - 1`` is the row a walk goes to when it does not open the
node (2n - 1: the end), and a row is a leaf iff skip[p] = p + 1.  A walk thus reads the tables forwards
only.  Tables (rows of reals, row-major):

    wnode: com (3) | r_open^2 | mass | h_max | bbox min (3) | bbox max (3) | radius
           (leaves: x, 0, m, h, x, x, 0; radius = |com - farthest bbox corner|, a bound on |x_j - com|)
    wmom:  second moment I = sum_j m_j (x_j - com)(x_j - com)^T  (xx yy zz xy xz yz)

the traceless quadrupole is Q = 3 I - tr(I) 1.
"""


import taichi as ti

from taisph.gravity.softening import KERNEL

W_COM = 0
W_ROPEN2 = 3
W_MASS = 4
W_HMAX = 5
W_BOX = 6     # bbox min (3) | bbox max (3)
W_RAD = 12    # radius about the com: distance to the farthest corner of the bbox
W_COLS = 13
MOM_INDEX = ((0, 3, 4), (3, 1, 5), (4, 5, 2))   # (a, b) -> column of I_ab in wmom


def _is_cuda() -> bool:
    return ti.lang.impl.current_cfg().arch == ti.cuda


@ti.func
def _clz64(v):
    """Leading zeros of a 64-bit integer, from two 32-bit counts (portable across backends)."""
    hi = ti.cast(v >> 32, ti.i32)
    lo = ti.cast(v & ti.i64(0xFFFFFFFF), ti.i32)
    r = 0
    if hi != 0:
        r = ti.math.clz(hi)
    else:
        r = 32 + ti.math.clz(lo)
    return r


@ti.func
def _delta(code: ti.template(), n, i, j):
    """Length of the common prefix of keys i and j, ties broken by the index (Karras 2012, sec. 4); -1 out."""
    r = -1
    if 0 <= j < n:
        ci = code[i]
        cj = code[j]
        if ci == cj:
            r = 64 + ti.math.clz(i ^ j)
        else:
            r = _clz64(ci ^ cj)
    return r


@ti.kernel
def gather_kernel(keys: ti.template(), values: ti.template(), x: ti.types.ndarray(),
                  m: ti.types.ndarray(), h: ti.types.ndarray(), n: ti.i32, mode: ti.template(),
                  code: ti.types.ndarray(), perm: ti.types.ndarray(), xs: ti.types.ndarray(),
                  ms: ti.types.ndarray(), hs: ti.types.ndarray()):
    """Copy the sorted keys out of the sort fields and gather x, m, h into Morton order."""
    for k in range(n):
        j = values[k]
        code[k] = keys[k]
        perm[k] = j
        for d in ti.static(range(3)):
            xs[k, d] = x[j, d]
        ms[k] = m[j]
        if ti.static(mode == KERNEL):
            hs[k] = h[j]
        else:
            hs[k] = 0.0


@ti.kernel
def karras_kernel(code: ti.types.ndarray(), n: ti.i32, child: ti.types.ndarray(),
                  rng: ti.types.ndarray(), parent: ti.types.ndarray(), counter: ti.types.ndarray(),
                  plen: ti.types.ndarray()):
    """Binary radix tree over the sorted keys, every internal node in parallel (Karras 2012, Fig. 4)."""
    parent[0] = -1
    for i in range(n - 1):
        counter[i] = 0
        d = 1
        if _delta(code, n, i, i + 1) < _delta(code, n, i, i - 1):
            d = -1
        dmin = _delta(code, n, i, i - d)
        lmax = 2
        while _delta(code, n, i, i + lmax * d) > dmin:
            lmax *= 2
        ll = 0
        t = lmax // 2
        while t >= 1:
            if _delta(code, n, i, i + (ll + t) * d) > dmin:
                ll += t
            t //= 2
        j = i + ll * d
        dnode = _delta(code, n, i, j)
        plen[i] = dnode
        s = 0
        div = 2
        while True:
            t2 = (ll + div - 1) // div
            if _delta(code, n, i, i + (s + t2) * d) > dnode:
                s += t2
            if t2 <= 1:
                break
            div *= 2
        gamma = i + s * d + ti.min(d, 0)
        lo = ti.min(i, j)
        hi = ti.max(i, j)
        left = gamma
        if lo == gamma:
            left = n - 1 + gamma
        right = gamma + 1
        if hi == gamma + 1:
            right = n - 1 + gamma + 1
        child[i, 0] = left
        child[i, 1] = right
        rng[i, 0] = lo
        rng[i, 1] = hi
        parent[left] = i
        parent[right] = i


@ti.kernel
def preorder_kernel(n: ti.i32, child: ti.types.ndarray(), rng: ti.types.ndarray(), pre: ti.types.ndarray(),
                    queue: ti.types.ndarray()):
    """DFS pre-order row of every node, top-down: pre[root] = 0 and, for an internal node v with children l, r,
    pre[l] = pre[v] + 1 and pre[r] = pre[v] + 2 count(l) (the left subtree holds 2 count(l) - 1 nodes).

    One serial pass over the internal nodes in breadth-first order (``queue``: n - 1 entries of scratch),
    O(n); on the CPU it replaced the parallel climb from every node to the root (:func:`climb_preorder_kernel`,
    O(n depth), a third of the build: 22 of 64 ms at 1e5 on one thread), which the GPU keeps.
    """
    ti.loop_config(serialize=True)
    for _ in range(1):
        pre[0] = 0
        if n > 1:
            queue[0] = 0
            head = 0
            tail = 1
            while head < tail:
                v = queue[head]
                head += 1
                left = child[v, 0]
                right = child[v, 1]
                cl = 1
                if left < n - 1:
                    cl = rng[left, 1] - rng[left, 0] + 1
                    queue[tail] = left
                    tail += 1
                if right < n - 1:
                    queue[tail] = right
                    tail += 1
                pre[left] = pre[v] + 1
                pre[right] = pre[v] + 2 * cl


@ti.kernel
def climb_preorder_kernel(n: ti.i32, child: ti.types.ndarray(), parent: ti.types.ndarray(),
                          rng: ti.types.ndarray(), pre: ti.types.ndarray()):
    """The same rows as :func:`preorder_kernel`, every node in parallel: pre = 2 lo - (right turns from the
    root) + depth (the nodes before v in pre-order are its depth ancestors and, for every right turn on its
    path, the whole left-sibling subtree; together those subtrees hold the lo leaves left of v: 2 lo - turns
    nodes).  O(n depth) work, but parallel: the GPU path (a serial pass would run on one GPU thread)."""
    for v in range(2 * n - 1):
        depth = 0
        turns = 0
        c = v
        while c != 0:
            p = parent[c]
            if child[p, 1] == c:
                turns += 1
            depth += 1
            c = p
        lo = v - (n - 1)
        if v < n - 1:
            lo = rng[v, 0]
        pre[v] = 2 * lo - turns + depth


@ti.kernel
def order_kernel(n: ti.i32, rng: ti.types.ndarray(), xs: ti.types.ndarray(), ms: ti.types.ndarray(),
                 hs: ti.types.ndarray(), pre: ti.types.ndarray(), skip: ti.types.ndarray(),
                 lo_row: ti.types.ndarray(), wnode: ti.types.ndarray(), wmom: ti.types.ndarray()):
    """From the pre-order rows (:func:`preorder_kernel`): skip pointer and first particle of every row, and the
    leaf rows' node data."""
    for v in range(2 * n - 1):
        lo = 0
        hi = 0
        if v >= n - 1:
            lo = v - (n - 1)
            hi = lo
        else:
            lo = rng[v, 0]
            hi = rng[v, 1]
        row = pre[v]
        skip[row] = row + 2 * (hi - lo + 1) - 1
        lo_row[row] = lo
        if v >= n - 1:
            for d in ti.static(range(3)):
                wnode[row, W_COM + d] = xs[lo, d]
                wnode[row, W_BOX + d] = xs[lo, d]
                wnode[row, W_BOX + 3 + d] = xs[lo, d]
            wnode[row, W_ROPEN2] = 0.0
            wnode[row, W_RAD] = 0.0
            wnode[row, W_MASS] = ms[lo]
            wnode[row, W_HMAX] = hs[lo]
            for q in ti.static(range(6)):
                wmom[row, q] = 0.0


@ti.func
def _load(row, wnode: ti.template(), wmom: ti.template()):
    """(mass, com, I (6), bbox min, bbox max, h_max) of the node in DFS row ``row``."""
    com = ti.Vector([wnode[row, W_COM], wnode[row, W_COM + 1], wnode[row, W_COM + 2]])
    bmin = ti.Vector([wnode[row, W_BOX + 0], wnode[row, W_BOX + 1], wnode[row, W_BOX + 2]])
    bmax = ti.Vector([wnode[row, W_BOX + 3], wnode[row, W_BOX + 4], wnode[row, W_BOX + 5]])
    mom = ti.Vector([wmom[row, q] for q in ti.static(range(6))])
    return wnode[row, W_MASS], com, mom, bmin, bmax, wnode[row, W_HMAX]


@ti.func
def _shift_moment(mom, mass, r):
    """Second moment about a new centre: I + m r r^T (parallel-axis theorem)."""
    return mom + mass * ti.Vector([r[0] * r[0], r[1] * r[1], r[2] * r[2], r[0] * r[1], r[0] * r[2],
                                   r[1] * r[2]])


@ti.kernel
def refit_kernel(n: ti.i32, child: ti.types.ndarray(), parent: ti.types.ndarray(),
                 counter: ti.types.ndarray(), plen: ti.types.ndarray(), bb: ti.types.ndarray(),
                 pre: ti.types.ndarray(), inv_theta: float, wnode: ti.types.ndarray(),
                 wmom: ti.types.ndarray()):
    """Bottom-up refit: from every leaf climb; the second child to reach a node computes it (Karras 2012).

    mass M = m_a + m_b, com = (m_a c_a + m_b c_b)/M, I = sum_c I_c + m_c (c_c - com)(c_c - com)^T,
    bbox = union, h_max = max; opening radius r_open = l/theta + |com - centre| (the COM-offset safety
    term of Barnes 1994 / Salmon & Warren 1994; centre = bbox centre).  The node size l is the side of the
    octree cell that holds the node -- the Morton cell of its common key prefix of plen - 1 bits, level
    floor((plen - 1)/3) -- and at least the longest side of its bounding box, so theta means what it means
    for the classical Barnes & Hut (1986) octree.
    """
    cube = ti.max(bb[3] - bb[0], bb[4] - bb[1], bb[5] - bb[2])
    if cube <= 0.0:
        cube = 1.0
    for k in range(n):
        p = parent[n - 1 + k]
        while p >= 0:
            if ti.static(_is_cuda()):
                ti.simt.grid.memfence()
            old = ti.atomic_add(counter[p], 1)
            if old == 0:
                break
            if ti.static(_is_cuda()):
                ti.simt.grid.memfence()
            ma, ca, ia, lo_a, hi_a, ha = _load(pre[child[p, 0]], wnode, wmom)
            mb, cb, ib, lo_b, hi_b, hb = _load(pre[child[p, 1]], wnode, wmom)
            mass = ma + mb
            com = 0.5 * (ca + cb)
            if mass > 0.0:
                com = (ma * ca + mb * cb) / mass
            mom = _shift_moment(ia, ma, ca - com) + _shift_moment(ib, mb, cb - com)
            bmin = ti.min(lo_a, lo_b)
            bmax = ti.max(hi_a, hi_b)
            ext = bmax - bmin
            size = ti.max(ext[0], ext[1], ext[2])
            if plen[p] <= 63:  # distinct keys (equal keys: plen >= 64, cell of one quantum)
                size = ti.max(size, cube / ti.pow(2.0, (plen[p] - 1) // 3))
            offset = (com - 0.5 * (bmin + bmax)).norm()    # radius (W_RAD): |com - farthest bbox corner|
            r_open = size * inv_theta + offset
            row = pre[p]
            for d in ti.static(range(3)):
                wnode[row, W_COM + d] = com[d]
                wnode[row, W_BOX + d] = bmin[d]
                wnode[row, W_BOX + 3 + d] = bmax[d]
            for q in ti.static(range(6)):
                wmom[row, q] = mom[q]
            wnode[row, W_ROPEN2] = r_open * r_open
            far = ti.max(com - bmin, bmax - com)
            wnode[row, W_RAD] = far.norm()
            wnode[row, W_MASS] = mass
            wnode[row, W_HMAX] = ti.max(ha, hb)
            p = parent[p]


@ti.func
def _multipole(r, mass, mom, eps2, quad: ti.template()):
    """Acceleration and potential (per G) at offset r = x - com of a node, monopole + quadrupole.

    With s^2 = r^2 + eps^2 (eps = 0 for kernel softening, where accepted nodes are beyond 2 h_ij)::

        pot/G = -M/s + 1/2 [tr(I)/s^3 - 3 r.I.r/s^5]
        g/G   = -M r/s^3 + [1.5 tr(I) r/s^5 + 3 I.r/s^5 - 7.5 (r.I.r) r/s^7]

    the second-order Taylor term of sum_j m_j phi(|x - x_j|); for eps = 0 it is the traceless form
    -1/2 r.Q.r/r^5 (e.g. Binney & Tremaine 2008, sec. 2.4; Hernquist 1987, ApJS 64, 715).
    """
    s2 = r.dot(r) + eps2
    inv = 1.0 / ti.sqrt(s2)
    inv2 = inv * inv
    inv3 = inv * inv2
    pot = -mass * inv
    g = -mass * inv3 * r
    if ti.static(quad):
        inv5 = inv3 * inv2
        ir = ti.Vector([mom[0] * r[0] + mom[3] * r[1] + mom[4] * r[2],
                        mom[3] * r[0] + mom[1] * r[1] + mom[5] * r[2],
                        mom[4] * r[0] + mom[5] * r[1] + mom[2] * r[2]])
        rir = r.dot(ir)
        tr = mom[0] + mom[1] + mom[2]
        pot += 0.5 * (tr * inv3 - 3.0 * rir * inv5)
        g += inv5 * ((1.5 * tr - 7.5 * rir * inv2) * r + 3.0 * ir)
    return g, pot


@ti.kernel
def bucket_kernel(n: ti.i32, leaf_size: ti.i32, rng: ti.types.ndarray(), parent: ti.types.ndarray(),
                  pre: ti.types.ndarray(), bstart: ti.types.ndarray()):
    """Walk groups (buckets): the largest nodes with at most ``leaf_size`` particles.

    bstart[k] = DFS row of the bucket whose first sorted particle is k, else -1.  The buckets are the nodes
    v with count(v) <= leaf_size < count(parent(v)) (or v the root); they partition the sorted particles.
    """
    for k in range(n):
        bstart[k] = -1
    for v in range(2 * n - 1):
        lo = 0
        cnt = 1
        if v < n - 1:
            lo = rng[v, 0]
            cnt = rng[v, 1] - rng[v, 0] + 1
        else:
            lo = v - (n - 1)
        if cnt <= leaf_size:
            pc = n + leaf_size                       # the root has no parent: count "above" any bucket
            p = parent[v]
            if p >= 0:
                pc = rng[p, 1] - rng[p, 0] + 1
            if pc > leaf_size:
                bstart[lo] = pre[v]


@ti.kernel
def compact_buckets_kernel(n: ti.i32, bstart: ti.types.ndarray(), brow: ti.types.ndarray(),
                           bfirst: ti.types.ndarray(), nb: ti.types.ndarray(), slot: ti.i32):
    """Compact list of the buckets in sorted order: brow[b] = DFS row, bfirst[b] = first sorted particle;
    nb[slot] = their number.  (A serial loop: the list is made once per build, O(n) and cheap.)"""
    ti.loop_config(serialize=True)
    for k in range(n):
        if bstart[k] >= 0:
            b = nb[slot]
            brow[b] = bstart[k]
            bfirst[b] = k
            nb[slot] = b + 1


@ti.kernel
def nest_buckets_kernel(nb: ti.types.ndarray(), bfirst: ti.types.ndarray(), sbfirst: ti.types.ndarray(),
                        sbb: ti.types.ndarray()):
    """Buckets nest in super-buckets (both are nodes of one tree, in sorted order): the buckets of super-bucket
    s are sbb[s] .. sbb[s+1]-1, sbb[s] the first bucket with bfirst >= sbfirst[s]; nb = (buckets,
    super-buckets).  One serial merge of the two sorted lists."""
    ti.loop_config(serialize=True)
    for _ in range(1):
        n_b, n_sb = nb[0], nb[1]
        b = 0
        for s in range(n_sb):
            while b < n_b and bfirst[b] < sbfirst[s]:
                b += 1
            sbb[s] = b
        sbb[n_sb] = n_b


@ti.kernel
def regather_kernel(x: ti.types.ndarray(), m: ti.types.ndarray(), h: ti.types.ndarray(), n: ti.i32,
                    mode: ti.template(), perm: ti.types.ndarray(), pre: ti.types.ndarray(),
                    counter: ti.types.ndarray(), xref: ti.types.ndarray(), xs: ti.types.ndarray(),
                    ms: ti.types.ndarray(), hs: ti.types.ndarray(), wnode: ti.types.ndarray(),
                    wmom: ti.types.ndarray(), disp2: ti.types.ndarray()):
    """Refit on the old topology, first half: gather the new x, m, h into the old sorted order and into the
    leaf rows, reset the climb counters, and disp2[0] = max_k |x_k - xref_k|^2 (displacement since the build).
    """
    for i in range(n - 1):
        counter[i] = 0
    disp2[0] = 0.0
    nblk = (n + 255) // 256
    for b in range(nblk):
        dmax = 0.0
        for k in range(b * 256, ti.min(n, (b + 1) * 256)):
            j = perm[k]
            row = pre[n - 1 + k]
            d2 = 0.0
            for d in ti.static(range(3)):
                xs[k, d] = x[j, d]
                wnode[row, W_COM + d] = x[j, d]
                wnode[row, W_BOX + d] = x[j, d]
                wnode[row, W_BOX + 3 + d] = x[j, d]
                d2 += (x[j, d] - xref[k, d]) ** 2
            dmax = ti.max(dmax, d2)
            ms[k] = m[j]
            wnode[row, W_MASS] = m[j]
            if ti.static(mode == KERNEL):
                hs[k] = h[j]
                wnode[row, W_HMAX] = h[j]
            for q in ti.static(range(6)):
                wmom[row, q] = 0.0
        ti.atomic_max(disp2[0], dmax)


@ti.kernel
def copy_positions_kernel(n: ti.i32, xs: ti.types.ndarray(), xref: ti.types.ndarray()):
    """xref = xs: the sorted positions of the last full build (reference of the refit displacement)."""
    for k, d in ti.ndrange(n, 3):
        xref[k, d] = xs[k, d]


SUPPORT_MARGIN = 1e-5   # relative widening of the kernel support in the f32 split (see _beyond_support)
M_COLS = 10    # a multipole entry of the interaction list (a column of mlist): com (3) | mass | I (6)
P_COLS = 5     # a particle entry (a column of plist): x (3) | m | h
ENERGY_BLOCK = 256


# -- the precision of the interactions --------------------------------------------------------------------
#
# The walk's interactions -- its lists (multipoles, particles) with their sums, and the local expansions
# (M2L, L2P) -- are f64, or f32 (TreeGravity's ``interaction_precision``): then every list entry, every
# M2L offset and every L2P offset is taken relative to its group's centre c and in the walk's units
# (lengths in l, the root box's largest side; masses in M, the root's mass: :func:`_units`), so that f32
# holds it without overflow for any SI bodies (I ~ M R^2 ~ 1e38 kg m^2 for a planet would not fit) and
# with the resolution of the separations; the sums are made in f32 and added to the accumulated
# accelerations in the runtime's precision times M/l^2 (acceleration) and M/l (potential).  The tree and
# the walk's decisions stay in the runtime's precision.  With dt = f64 every helper below is the identity
# and the code is the former f64 code, bit for bit.

@ti.func
def _k(v, dt: ti.template()):
    """The constant v in the interactions' precision dt (a Python float is f64 in a kernel and would
    promote an f32 expression)."""
    return ti.cast(v, dt)


@ti.func
def _rel(v, c, inv_l, dt: ti.template()):
    """A coordinate as the lists hold it: v itself (f64), or (v - c)/l in f32."""
    if ti.static(dt == ti.f32):
        return ti.cast((v - c) * inv_l, dt)
    else:
        return v


@ti.func
def _scaled(v, inv_unit, dt: ti.template()):
    """A length (inv_unit = 1/l) or a mass (1/M) as the lists hold it: v (f64), or v / unit in f32."""
    if ti.static(dt == ti.f32):
        return ti.cast(v * inv_unit, dt)
    else:
        return v


@ti.func
def _unscaled(v, fac, dt: ti.template()):
    """A sum back in the units of the state: v itself (f64 sums), or fac v (f32 sums in the walk's units)."""
    if ti.static(dt == ti.f32):
        return fac * v            # fac is the runtime's float: f64 promotes the f32 sum
    else:
        return v


@ti.func
def _units(wnode: ti.template()):
    """The walk's units for f32 interactions (see :func:`_rel`): l the root box's largest side, M the root's
    mass (row 0; 1 where zero); returns (1/l, 1/M, M/l^2, M/l)."""
    l_unit = 0.0
    for d in ti.static(range(3)):
        l_unit = ti.max(l_unit, wnode[0, W_BOX + 3 + d] - wnode[0, W_BOX + d])
    l_unit = ti.select(l_unit > 0.0, l_unit, 1.0)
    m_unit = ti.select(wnode[0, W_MASS] > 0.0, wnode[0, W_MASS], 1.0)
    inv_l = 1.0 / l_unit
    return inv_l, 1.0 / m_unit, m_unit * inv_l * inv_l, m_unit * inv_l


@ti.func
def _clear_of(lo, hi, sup, cur, wnode: ti.template(), mode: ti.template()):
    """True when the box [lo, hi] and node ``cur``'s box, inflated by ``sup`` (plus the node's largest h with
    kernel softening), do not overlap: no pair between them is within the softening support."""
    s = sup
    if ti.static(mode == KERNEL):
        s += wnode[cur, W_HMAX]
    apart = False
    for d in ti.static(range(3)):
        if lo[d] > wnode[cur, W_BOX + 3 + d] + s or hi[d] < wnode[cur, W_BOX + d] - s:
            apart = True
    return apart


@ti.func
def _put_node(lst: ti.template(), e, cur, com, wnode: ti.template(), wmom: ti.template(), quad: ti.template(),
              cen, inv_l, inv_m, dt: ti.template()):
    """Write node ``cur`` (com, mass and, with ``quad``, its second moment) as column ``e`` of a multipole
    list (layout M_COLS), in the interactions' precision dt (f32: com relative to the group centre ``cen`` in
    units of l, mass in M, I in M l^2)."""
    for d in ti.static(range(3)):
        lst[d, e] = _rel(com[d], cen[d], inv_l, dt)
    lst[3, e] = _scaled(wnode[cur, W_MASS], inv_m, dt)
    if ti.static(quad):
        for q in ti.static(range(6)):
            lst[4 + q, e] = _scaled(wmom[cur, q], inv_m * inv_l * inv_l, dt)


@ti.func
def _mult_sum(px, py, pz, mbase, nm, mlist: ti.template(), eps2, quad: ti.template(), dt: ti.template()):
    """(a_x, a_y, a_z, phi) at (px, py, pz) of the nm multipoles mlist[:, mbase:mbase+nm] (monopole +
    quadrupole, see :func:`_multipole`): a branch-free loop over contiguous columns (SIMD), in the
    interactions' precision dt."""
    ax = _k(0.0, dt)
    ay = _k(0.0, dt)
    az = _k(0.0, dt)
    phi = _k(0.0, dt)
    for e in range(mbase, mbase + nm):
        rx = px - mlist[0, e]
        ry = py - mlist[1, e]
        rz = pz - mlist[2, e]
        mass = mlist[3, e]
        inv = _k(1.0, dt) / ti.sqrt(rx * rx + ry * ry + rz * rz + eps2)
        inv2 = inv * inv
        inv3 = inv * inv2
        phi -= mass * inv
        gm = mass * inv3
        if ti.static(quad):
            ixx = mlist[4, e]
            iyy = mlist[5, e]
            izz = mlist[6, e]
            ixy = mlist[7, e]
            ixz = mlist[8, e]
            iyz = mlist[9, e]
            irx = ixx * rx + ixy * ry + ixz * rz
            iry = ixy * rx + iyy * ry + iyz * rz
            irz = ixz * rx + iyz * ry + izz * rz
            rir = rx * irx + ry * iry + rz * irz
            tr = ixx + iyy + izz
            inv5 = inv3 * inv2
            phi += _k(0.5, dt) * (tr * inv3 - _k(3.0, dt) * rir * inv5)
            c = inv5 * (_k(1.5, dt) * tr - _k(7.5, dt) * rir * inv2) - gm
            t5 = _k(3.0, dt) * inv5
            ax += c * rx + t5 * irx
            ay += c * ry + t5 * iry
            az += c * rz + t5 * irz
        else:
            ax -= gm * rx
            ay -= gm * ry
            az -= gm * rz
    return ax, ay, az, phi


@ti.func
def _newton_sum(px, py, pz, base, cnt, lst: ti.template(), dt: ti.template()):
    """(a_x, a_y, a_z, phi) at (px, py, pz) of the cnt point masses lst[0:4, base:base+cnt] (x, y, z, m), all
    outside the kernel support: -m r/r^3, -m/r (the far branch of :func:`_pair_kernel_branchless`), in
    the interactions' precision dt."""
    ax = _k(0.0, dt)
    ay = _k(0.0, dt)
    az = _k(0.0, dt)
    phi = _k(0.0, dt)
    for e in range(base, base + cnt):
        rx = px - lst[0, e]
        ry = py - lst[1, e]
        rz = pz - lst[2, e]
        mj = lst[3, e]
        inv_r = _k(1.0, dt) / ti.sqrt(rx * rx + ry * ry + rz * rz)
        f = inv_r * inv_r * inv_r
        ax -= mj * f * rx
        ay -= mj * f * ry
        az -= mj * f * rz
        phi -= mj * inv_r
    return ax, ay, az, phi


@ti.func
def _box_of(lo, hi, xs: ti.template(), hs: ti.template()):
    """Bounding box [b_lo, b_hi] and largest smoothing length of the sorted particles lo..hi-1."""
    blo = ti.Vector([xs[lo, 0], xs[lo, 1], xs[lo, 2]])
    bhi = blo
    hb = hs[lo]
    for i in range(lo + 1, hi):
        xi = ti.Vector([xs[i, 0], xs[i, 1], xs[i, 2]])
        blo = ti.min(blo, xi)
        bhi = ti.max(bhi, xi)
        hb = ti.max(hb, hs[i])
    return blo, bhi, hb


@ti.func
def _beyond_support(qx, qy, qz, qh, blo, bhi, hb, dt: ti.template()):
    """dist(x_j, box)^2 > (h_b + h_j)^2: source j is outside the kernel support of every particle of the box
    (in the interactions' precision dt; with f32 the support is widened by SUPPORT_MARGIN, so that rounding can
    only send a pair that is just outside to the kernel list, never one inside to the Newtonian list)."""
    zero = _k(0.0, dt)
    dx = ti.max(blo[0] - qx, zero) + ti.max(qx - bhi[0], zero)
    dy = ti.max(blo[1] - qy, zero) + ti.max(qy - bhi[1], zero)
    dz = ti.max(blo[2] - qz, zero) + ti.max(qz - bhi[2], zero)
    sup = hb + qh
    if ti.static(dt == ti.f32):
        sup *= _k(1.0 + SUPPORT_MARGIN, dt)
    return dx * dx + dy * dy + dz * dz > sup * sup


@ti.func
def _flush(mbase, pbase, nm, npr, lo, hi, xs: ti.template(), hs: ti.template(), mlist: ti.template(),
           plist: ti.template(), pidx: ti.template(), slist: ti.template(), sidx: ti.template(), sub,
           eps2, mode: ti.template(), quad: ti.template(), asort: ti.template(), cen, inv_l, a_fac, p_fac,
           dt: ti.template(), with_pot: ti.template()):
    """Evaluate an interaction list (nm multipoles, npr source particles) for the bucket particles lo..hi-1;
    returns the pairs summed with the softening kernel and all pairs, summed over the particles.

    The list is stored by columns (structure of arrays), so the loops over its entries read contiguous
    memory and are free of branches: the compiler turns them into SIMD loops.  Each particle sums the whole
    list in registers and adds the result to its row of ``asort`` once.  A source particle whose sorted
    index is the particle's own is the self pair and contributes nothing.

    Kernel softening, two levels: first the bucket (box [b_lo, b_hi], largest smoothing length h_b): the
    source particles j with dist(x_j, box)^2 > (h_b + h_j)^2 -- for every target i then |x_i - x_j| >
    h_i + h_j = 2 h_ij, beyond the kernel's support, where its force is exactly Newtonian -- are copied into
    a Newtonian list N0 (columns of ``slist`` from pbase), the others into a kernel list K0 (from the middle
    of ``slist``, their sorted indices in ``sidx``), branch-free (both slots written, one counter advanced).
    Then, per sub-group of ``sub`` consecutive (Morton-sorted) particles of the bucket (box [g_lo, g_hi],
    h_g), K0 is split the same way into N1 (columns of ``plist`` from pbase, no longer needed) and K1
    (``plist`` down from pbase + npr; indices in ``pidx``).  Each particle of the sub-group sums N0 and N1
    with -m r/r^3, -m/r (:func:`_newton_sum`, the expressions of the far branch of
    :func:`_pair_kernel_branchless`, so the same bits per pair) and only K1 with the kernel: every pair
    within the support is still summed with the kernel, and the order of every sum is fixed.

    In the interactions' precision ``dt``: with f32 the targets, the boxes and the smoothing lengths are taken
    relative to the bucket centre ``cen`` in units of l (``inv_l`` = 1/l, as the walk wrote the lists) and
    each particle's sums, made in f32, are added to ``asort`` times ``a_fac`` = M/l^2 (acceleration) and
    ``p_fac`` = M/l (potential); with f64 all of these are the identity and the code is the former one.
    ``with_pot`` False: the potential is not added to ``asort`` (its terms are then dead code).
    """
    nsoft = 0
    npair = 0
    if ti.static(mode == KERNEL):
        kbase = pbase + slist.shape[1] // 2
        # level 0, the whole bucket: plist -> Newtonian N0 (slist from pbase) | kernel K0 (slist from kbase)
        blo64, bhi64, hb64 = _box_of(lo, hi, xs, hs)
        blo = _rel(blo64, cen, inv_l, dt)
        bhi = _rel(bhi64, cen, inv_l, dt)
        hb = _scaled(hb64, inv_l, dt)
        n0 = 0
        k0 = 0
        for e in range(pbase, pbase + npr):
            qx = plist[0, e]
            qy = plist[1, e]
            qz = plist[2, e]
            qm = plist[3, e]
            qh = plist[4, e]
            far = _beyond_support(qx, qy, qz, qh, blo, bhi, hb, dt)
            en = pbase + n0
            ek = kbase + k0
            slist[0, en] = qx
            slist[1, en] = qy
            slist[2, en] = qz
            slist[3, en] = qm
            slist[0, ek] = qx
            slist[1, ek] = qy
            slist[2, ek] = qz
            slist[3, ek] = qm
            slist[4, ek] = qh
            sidx[ek - kbase + pbase] = pidx[e]
            n0 += ti.select(far, 1, 0)
            k0 += ti.select(far, 0, 1)
        pend = pbase + npr
        for gi in range((hi - lo + sub - 1) // sub):
            # level 1, a sub-group: K0 -> Newtonian N1 (plist from pbase) | kernel K1 (plist down from pend)
            g0 = lo + gi * sub
            g1 = ti.min(g0 + sub, hi)
            glo64, ghi64, hg64 = _box_of(g0, g1, xs, hs)
            glo = _rel(glo64, cen, inv_l, dt)
            ghi = _rel(ghi64, cen, inv_l, dt)
            hg = _scaled(hg64, inv_l, dt)
            nn = 0
            nk = 0
            for e in range(kbase, kbase + k0):
                qx = slist[0, e]
                qy = slist[1, e]
                qz = slist[2, e]
                qm = slist[3, e]
                qh = slist[4, e]
                far = _beyond_support(qx, qy, qz, qh, glo, ghi, hg, dt)
                en = pbase + nn
                ek = pend - 1 - nk
                plist[0, en] = qx
                plist[1, en] = qy
                plist[2, en] = qz
                plist[3, en] = qm
                plist[0, ek] = qx
                plist[1, ek] = qy
                plist[2, ek] = qz
                plist[3, ek] = qm
                plist[4, ek] = qh
                pidx[ek] = sidx[e - kbase + pbase]
                nn += ti.select(far, 1, 0)
                nk += ti.select(far, 0, 1)
            nsoft += nk * (g1 - g0)
            npair += npr * (g1 - g0)
            for i in range(g0, g1):
                px = _rel(xs[i, 0], cen[0], inv_l, dt)
                py = _rel(xs[i, 1], cen[1], inv_l, dt)
                pz = _rel(xs[i, 2], cen[2], inv_l, dt)
                ax, ay, az, phi = _mult_sum(px, py, pz, mbase, nm, mlist, _scaled(eps2, inv_l * inv_l, dt), quad, dt)
                bx, by, bz, bphi = _newton_sum(px, py, pz, pbase, n0, slist, dt)
                cx, cy, cz, cphi = _newton_sum(px, py, pz, pbase, nn, plist, dt)
                ax += bx + cx
                ay += by + cy
                az += bz + cz
                phi += bphi + cphi
                hi_i = _scaled(hs[i], inv_l, dt)
                for e in range(pend - nk, pend):
                    rx = px - plist[0, e]
                    ry = py - plist[1, e]
                    rz = pz - plist[2, e]
                    mj = plist[3, e]
                    f, p = _pair_kernel_branchless(rx * rx + ry * ry + rz * rz, _k(0.5, dt) * (hi_i + plist[4, e]), dt)
                    own = pidx[e] == i
                    f = ti.select(own, _k(0.0, dt), f)
                    p = ti.select(own, _k(0.0, dt), p)
                    ax -= mj * f * rx
                    ay -= mj * f * ry
                    az -= mj * f * rz
                    phi += mj * p
                asort[i, 0] = asort[i, 0] + _unscaled(ax, a_fac, dt)
                asort[i, 1] = asort[i, 1] + _unscaled(ay, a_fac, dt)
                asort[i, 2] = asort[i, 2] + _unscaled(az, a_fac, dt)
                if ti.static(with_pot):
                    asort[i, 3] = asort[i, 3] + _unscaled(phi, p_fac, dt)
    else:
        for i in range(lo, hi):
            px = _rel(xs[i, 0], cen[0], inv_l, dt)
            py = _rel(xs[i, 1], cen[1], inv_l, dt)
            pz = _rel(xs[i, 2], cen[2], inv_l, dt)
            e2 = _scaled(eps2, inv_l * inv_l, dt)
            ax, ay, az, phi = _mult_sum(px, py, pz, mbase, nm, mlist, e2, quad, dt)
            for e in range(pbase, pbase + npr):
                rx = px - plist[0, e]
                ry = py - plist[1, e]
                rz = pz - plist[2, e]
                mj = plist[3, e]
                s2 = rx * rx + ry * ry + rz * rz + e2
                pos = s2 > _k(0.0, dt)
                inv = _k(1.0, dt) / ti.sqrt(ti.select(pos, s2, _k(1.0, dt)))
                f = ti.select(pos, inv * inv * inv, _k(0.0, dt))
                p = ti.select(pos, -inv, _k(0.0, dt))
                own = pidx[e] == i
                f = ti.select(own, _k(0.0, dt), f)
                p = ti.select(own, _k(0.0, dt), p)
                ax -= mj * f * rx
                ay -= mj * f * ry
                az -= mj * f * rz
                phi += mj * p
            asort[i, 0] = asort[i, 0] + _unscaled(ax, a_fac, dt)
            asort[i, 1] = asort[i, 1] + _unscaled(ay, a_fac, dt)
            asort[i, 2] = asort[i, 2] + _unscaled(az, a_fac, dt)
            if ti.static(with_pot):
                asort[i, 3] = asort[i, 3] + _unscaled(phi, p_fac, dt)
        nsoft = npr * (hi - lo)
        npair = nsoft
    return nsoft, npair


@ti.func
def _pair_kernel_branchless(r2, h, dt: ti.template()):
    """:func:`taisph.gravity.softening.cubic_spline_softening` written with selects instead of branches
    (the same pieces; every piece is evaluated, safe arguments where it is not the one selected), so that a
    loop over pairs vectorises; 1/q is h/r, and 1/r and 1/h come from one division, 1/(r h) (one square
    root and one division per pair).  Returns (phi'(r)/r, phi(r)); (0, 0) for r = 0 outside the support
    (h = 0).  In the interactions' precision dt (every constant cast to it, see :func:`_k`).
    """
    far = r2 >= _k(4.0, dt) * h * h
    pos = r2 > _k(0.0, dt)
    hs = ti.select(h > _k(0.0, dt), h, _k(1.0, dt))
    r = ti.sqrt(ti.select(pos, r2, _k(1.0, dt)))
    inv_rh = _k(1.0, dt) / (r * hs)              # one division for both 1/r and 1/h
    inv_r = hs * inv_rh
    inv_h = r * inv_rh
    q = r2 * inv_r * inv_h                       # 0 for r = 0 (r, inv_r are those of r^2 := 1 there)
    q2 = q * q
    q3 = q2 * q
    inv_h3 = inv_h * inv_h * inv_h
    inv_q = ti.min(hs * inv_r, _k(2.0, dt))      # 1/q = h/r, used by the outer piece only (q >= 1)
    f_in = (_k(4.0 / 3.0, dt) - _k(1.2, dt) * q2 + _k(0.5, dt) * q3) * inv_h3
    p_in = (_k(2.0 / 3.0, dt) * q2 - _k(0.3, dt) * q2 * q2 + _k(0.1, dt) * q2 * q3 - _k(1.4, dt)) * inv_h
    f_out = (_k(8.0 / 3.0, dt) - _k(3.0, dt) * q + _k(1.2, dt) * q2 - q3 / _k(6.0, dt)
             - inv_q * inv_q * inv_q / _k(15.0, dt)) * inv_h3
    p_out = (_k(4.0 / 3.0, dt) * q2 - q3 + _k(0.3, dt) * q2 * q2 - q2 * q3 / _k(30.0, dt) - _k(1.6, dt)
             + inv_q / _k(15.0, dt)) * inv_h
    f_k = ti.select(q < _k(1.0, dt), f_in, f_out)
    p_k = ti.select(q < _k(1.0, dt), p_in, p_out)
    f_n = ti.select(pos, inv_r * inv_r * inv_r, _k(0.0, dt))
    p_n = ti.select(pos, -inv_r, _k(0.0, dt))
    return ti.select(far, f_n, f_k), ti.select(far, p_n, p_k)


# -- local (Taylor) expansions about a bucket centre ------------------------------------------------------
#
# Symmetric tensors are stored by their sorted index tuples: rank 2 (xx yy zz xy xz yz, as wmom), rank 3
# (10 components) and rank 4 (15).  The tables below, made once in Python, drive ti.static loops.

def _sorted_tuples(rank: int) -> list:
    out = []

    def rec(prefix, start):
        if len(prefix) == rank:
            out.append(tuple(prefix))
            return
        for a in range(start, 3):
            rec(prefix + [a], a)
    rec([], 0)
    return out


def _perms(t: tuple) -> int:
    """Number of distinct orderings of the index tuple t (its multiplicity in a full symmetric sum)."""
    from math import factorial
    r = factorial(len(t))
    for a in range(3):
        r //= factorial(t.count(a))
    return r


SYM2 = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
SYM3 = tuple(_sorted_tuples(3))
SYM4 = tuple(_sorted_tuples(4))
SYM5 = tuple(_sorted_tuples(5))
_S2 = {t: k for k, t in enumerate(SYM2)}
_S3 = {t: k for k, t in enumerate(SYM3)}
_S4 = {t: k for k, t in enumerate(SYM4)}
_S5 = {t: k for k, t in enumerate(SYM5)}
# For the rank-(k+1) tensor contracted with k copies of y, per output component i: (slot of the sorted
# (i, rest), sorted rest, multiplicity of rest).
_C2 = tuple(tuple((_S2[tuple(sorted((i, j)))], (j,), 1) for j in range(3)) for i in range(3))
_C3 = tuple(tuple((_S3[tuple(sorted((i,) + t))], t, float(_perms(t))) for t in SYM2) for i in range(3))
_C4 = tuple(tuple((_S4[tuple(sorted((i,) + t))], t, float(_perms(t))) for t in SYM3) for i in range(3))
_C5 = tuple(tuple((_S5[tuple(sorted((i,) + t))], t, float(_perms(t))) for t in SYM4) for i in range(3))
_P2 = tuple(float(_perms(t)) for t in SYM2)
_P3 = tuple(float(_perms(t)) for t in SYM3)
_P4 = tuple(float(_perms(t)) for t in SYM4)
_P5 = tuple(float(_perms(t)) for t in SYM5)
_E2 = tuple(float(a == b) for a, b in SYM2)
# Kronecker deltas of the derivative tensors of 1/r (python constants inside the kernels).
_D3 = tuple((float(b == c), float(a == c), float(a == b)) for a, b, c in SYM3)
_D4 = tuple((float(c == d), float(b == d), float(b == c), float(a == d), float(a == c), float(a == b))
            for a, b, c, d in SYM4)
_DD4 = tuple(d[0] * d[5] + d[1] * d[4] + d[2] * d[3] for d in _D4)


def _d5_terms(t: tuple) -> tuple:
    """D_abcde of 1/r for the sorted tuple t: the index patterns of its delta R R R (10) and delta delta R
    (15) terms, as (pairs, singles) of positions, for the ones whose deltas hold."""
    from itertools import combinations
    ones = []
    for p in combinations(range(5), 2):
        if t[p[0]] == t[p[1]]:
            ones.append(tuple(t[k] for k in range(5) if k not in p))
    twos = []
    for z in range(5):
        rest = [k for k in range(5) if k != z]
        a = rest[0]
        for b in rest[1:]:
            c, d = [k for k in rest if k not in (a, b)]
            if t[a] == t[b] and t[c] == t[d]:
                twos.append(t[z])
    return tuple(ones), tuple(twos)


_D5 = tuple(_d5_terms(t) for t in SYM5)
_D3_ANY = tuple(any(d) for d in _D3)
_D4_ANY = tuple(any(d) for d in _D4)
_D5_Y3 = tuple(tuple(_S3[tuple(sorted(tp))] for tp in d[0]) for d in _D5)   # y3 slots of the delta-R-R-R terms
# For the delta pattern j of _D4 (the delta of two of the four indices), the pair slot of the other two.
_D4_Y2 = tuple(tuple(_S2[tuple(sorted((t[p], t[q])))] for p, q in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)))
               for t in SYM4)


def _traceless_derived(sym: tuple, index: dict) -> tuple:
    """For a symmetric traceless tensor stored by the sorted index tuples ``sym``: (slot, slot of t - zz + xx,
    slot of t - zz + yy) for every tuple t with two or more z indices, ordered so that each one's two sources
    come before it (T_..zz = -(T_..xx + T_..yy)); the 2n + 1 tuples with at most one z are independent."""
    out = []
    for k, t in sorted(enumerate(sym), key=lambda kt: kt[1].count(2)):
        if t.count(2) >= 2:
            rest = list(t)
            rest.remove(2)
            rest.remove(2)
            out.append((k, index[tuple(sorted(rest + [0, 0]))], index[tuple(sorted(rest + [1, 1]))]))
    return tuple(out)


_FREE2 = tuple(t.count(2) < 2 for t in SYM2)    # the components computed when the tensors are traceless
_FREE3 = tuple(t.count(2) < 2 for t in SYM3)
_FREE4 = tuple(t.count(2) < 2 for t in SYM4)
_FREE5 = tuple(t.count(2) < 2 for t in SYM5)
_TL2 = _traceless_derived(SYM2, _S2)
_TL3 = _traceless_derived(SYM3, _S3)
_TL4 = _traceless_derived(SYM4, _S4)
_TL5 = _traceless_derived(SYM5, _S5)
_PAIR = tuple(tuple(_S2[tuple(sorted((a, b)))] for b in range(3)) for a in range(3))
L_COLS = 1 + 3 + 6 + 10 + 15 + 21     # a local expansion: P0 | A0 (3) | A1 (6) | A2 (10) | A3 (15) | A4 (21)


@ti.func
def _delta_sum(v, i: ti.template(), l: ti.template(), m: ti.template(), dt: ti.template()):
    """delta_il v_m + delta_im v_l + delta_lm v_i for the static indices (i, l, m): only the deltas that hold
    are written (the M2L's quadrupole terms, :func:`_m2l`)."""
    s = _k(0.0, dt)
    if ti.static(i == l):
        s += v[m]
    if ti.static(i == m):
        s += v[l]
    if ti.static(l == m):
        s += v[i]
    return s


@ti.func
def _m2l(loc, lrow: ti.template(), start, cnt, cx, cy, cz, wnode: ti.template(), wmom: ti.template(), eps2,
         quad: ti.template(), traceless: ti.template(), inv_l, inv_m, dt: ti.template()):
    """Local expansion about the group centre c of the cnt nodes (com, mass, I) in the DFS rows
    lrow[start:start+cnt] of the node tables ``wnode``, ``wmom``, added to ``loc`` term by term.

    With R = c - com, s^2 = R^2 + eps^2 and D the derivative tensors of g = 1/s (eps = 0 for kernel
    softening; for Plummer softening every formula holds with s in place of r), n = 1..5::

        D_i     = -R_i/s^3,    D_ij = 3 R_i R_j/s^5 - delta_ij/s^3,
        D_ijk   = -15 R_i R_j R_k/s^7 + 3 (R_i delta_jk + 2 more)/s^5,
        D_ijkl  = 105 R_i R_j R_k R_l/s^9 - 15 (R_i R_j delta_kl + 5 more)/s^7 + 3 (delta_ij delta_kl + 2 more)/s^5,
        D_ijklm = -945 R^5/s^11 + 105 (delta R R R, 10 terms)/s^9 - 15 (delta delta R, 15 terms)/s^7

    (the n-th derivative of 1/r: sum over k of (-1)^(n-k) (2n-2k-1)!! / r^(2n-2k+1) times the symmetrised
    products of k deltas and n - 2k components of R).  A node of mass M and second moment I has the
    potential -(M g + 1/2 I_jk D_jk g) (the quadrupole expansion of :func:`_multipole`), whose Taylor series
    in the offset y = x - c of a target gives the acceleration

        a_i(y) = A0_i + A1_ij y_j + 1/2 A2_ijk y_j y_k + 1/6 A3_ijkl y_j y_k y_l + 1/24 A4_ijklm y_j y_k y_l y_m
        A0_i = M D_i + 1/2 I_jk D_ijk,   A1_il = M D_il + 1/2 I_jk D_ijkl,   A2_ilm = M D_ilm + 1/2 I_jk D_jkilm,
        A3 = M D^(4),   A4 = M D^(5),   P0 = -M/s + 1/2 (tr I/s^3 - 3 R.I.R/s^5)

    and the potential phi(y) = P0 - A0.y - 1/2 A1.yy - 1/6 A2.yyy - 1/24 A3.yyyy - 1/120 A4.yyyyy: the
    acceleration of the monopole to fourth and of the quadrupole to second order in y, both truncation
    errors of fifth order in (r_node + r_group)/|R| relative to M/R^2; the octupole left out of the node's
    expansion is third order, as in the per-particle multipoles (odd moments of a node are often small).
    The quadrupole contractions, written out (I R the vector I_jk R_k, R.I.R = R_j I_jk R_k)::

        1/2 I_jk D_ijkl = 52.5 (R.I.R) R_i R_l/s^9 + 1.5 (2 I_il + tr I delta_il)/s^5
                          - 7.5 [2 R_i (I R)_l + 2 R_l (I R)_i + tr I R_i R_l + (R.I.R) delta_il]/s^7
        1/2 I_jk D_jkilm = -472.5 (R.I.R) R_i R_l R_m/s^11
                           + 52.5 [tr I R_i R_l R_m + 2 ((I R)_i R_l R_m + 2 more) + (R.I.R)(delta_il R_m + 2 more)]/s^9
                           - 7.5 [2 ((I R)_i delta_lm + 2 more) + ((tr I delta_lm + 2 I_lm) R_i + 2 more)]/s^7

    (Cartesian multipole-to-local translation as in the fast multipole method of Greengard & Rokhlin 1987
    and falcON: Dehnen 2000, ApJ 536, L39; Dehnen 2002, J. Comput. Phys. 179, 27, sec. 2.)  Returns the
    L_COLS coefficients (P0 | A0 | A1 | A2 | A3 | A4 by sorted index tuples): ``loc`` plus the terms of
    the rows, in order.

    ``traceless`` (eps = 0 only): 1/r is harmonic away from r = 0, so every D^(n) with n >= 2 is traceless
    in any two indices (D_ij: 3 R^2/r^5 - 3/r^3 = 0), and so are A1 ... A4 (the moments contract other
    indices).  A symmetric traceless tensor of rank n has 2n + 1 independent components, those with at
    most one z index (``_FREE2`` ...); the loop sums only these (36 of the 56 coefficients, fewer
    accumulators and operations per term) and the others follow from the sums, T_..zz = -(T_..xx + T_..yy)
    (``_TL2`` ...): the same expansion to round-off.  With Plummer softening (s^2 = r^2 + eps^2) the D
    tensors are not traceless and all components are summed.

    In the interactions' precision ``dt`` (see :func:`_units`): with f32 the offset R, the masses and the
    moments in the walk's units (lengths l, masses M), and the coefficients summed in f32.
    """
    for e in range(start, start + cnt):
        row = lrow[e]
        rx = _scaled(cx - wnode[row, W_COM], inv_l, dt)
        ry = _scaled(cy - wnode[row, W_COM + 1], inv_l, dt)
        rz = _scaled(cz - wnode[row, W_COM + 2], inv_l, dt)
        r = ti.Vector([rx, ry, rz])
        mass = _scaled(wnode[row, W_MASS], inv_m, dt)
        inv = _k(1.0, dt) / ti.sqrt(rx * rx + ry * ry + rz * rz + _scaled(eps2, inv_l * inv_l, dt))
        inv2 = inv * inv
        j3 = inv * inv2                  # powers of 1/s
        j5 = j3 * inv2
        j7 = j5 * inv2
        j9 = j7 * inv2
        m3 = mass * j3
        c5 = _k(3.0, dt) * mass * j5     # the coefficients of D^(n) (times the mass), see the docstring
        c7 = _k(15.0, dt) * mass * j7
        c9 = _k(105.0, dt) * mass * j9
        c11 = _k(945.0, dt) * mass * j9 * inv2
        # the monomials of R by sorted index tuples, each one product from the rank below
        y2 = ti.Vector([r[SYM2[k][0]] * r[SYM2[k][1]] for k in ti.static(range(6))])
        y3 = ti.Vector([y2[_S2[SYM3[k][:2]]] * r[SYM3[k][2]] for k in ti.static(range(10))])
        y4 = ti.Vector([y3[_S3[SYM4[k][:3]]] * r[SYM4[k][3]] for k in ti.static(range(15))])
        y5 = ti.Vector([y4[_S4[SYM5[k][:4]]] * r[SYM5[k][4]] for k in ti.static(range(21))])
        p0 = -mass * inv
        a0 = -m3 * r
        # Only the terms whose Kronecker deltas hold are written (ti.static): the compiler keeps x * 0.0.
        a1 = ti.Vector([0.0 for _ in ti.static(range(6))], dt=dt)
        for k in ti.static(range(6)):
            if ti.static(not traceless or _FREE2[k]):
                v = c5 * y2[k]
                if ti.static(_E2[k] != 0.0):
                    v -= m3
                a1[k] = v
        a2 = ti.Vector([0.0 for _ in ti.static(range(10))], dt=dt)
        for k in ti.static(range(10)):
            if ti.static(not traceless or _FREE3[k]):
                v = -c7 * y3[k]
                if ti.static(_D3_ANY[k]):
                    s = _k(0.0, dt)
                    for j in ti.static(range(3)):
                        if ti.static(_D3[k][j] != 0.0):
                            s += r[SYM3[k][j]]
                    v += c5 * s
                a2[k] = v
        a3 = ti.Vector([0.0 for _ in ti.static(range(15))], dt=dt)
        for k in ti.static(range(15)):
            if ti.static(not traceless or _FREE4[k]):
                v = c9 * y4[k]
                if ti.static(_D4_ANY[k]):
                    s = _k(0.0, dt)
                    for j in ti.static(range(6)):
                        if ti.static(_D4[k][j] != 0.0):
                            s += y2[_D4_Y2[k][j]]
                    v -= c7 * s
                if ti.static(_DD4[k] != 0.0):
                    v += c5 * _k(_DD4[k], dt)
                a3[k] = v
        a4 = ti.Vector([0.0 for _ in ti.static(range(21))], dt=dt)
        for k in ti.static(range(21)):
            if ti.static(not traceless or _FREE5[k]):
                v = -c11 * y5[k]
                if ti.static(_D5_Y3[k] != ()):
                    s = _k(0.0, dt)
                    for q in ti.static(_D5_Y3[k]):
                        s += y3[q]
                    v += c9 * s
                if ti.static(_D5[k][1] != ()):
                    s = _k(0.0, dt)
                    for z in ti.static(_D5[k][1]):
                        s += r[z]
                    v -= c7 * s
                a4[k] = v
        if ti.static(quad):
            mom = ti.Vector([_scaled(wmom[row, q], inv_m * inv_l * inv_l, dt) for q in ti.static(range(6))])
            ir = ti.Vector([mom[0] * rx + mom[3] * ry + mom[4] * rz, mom[3] * rx + mom[1] * ry + mom[5] * rz,
                            mom[4] * rx + mom[5] * ry + mom[2] * rz])
            rir = r.dot(ir)
            tr = mom[0] + mom[1] + mom[2]
            p0 += _k(0.5, dt) * (tr * j3 - _k(3.0, dt) * rir * j5)
            a0 += j5 * ((_k(1.5, dt) * tr - _k(7.5, dt) * rir * inv2) * r + _k(3.0, dt) * ir)
            q5 = _k(1.5, dt) * j5
            q7 = _k(-7.5, dt) * j7
            q9 = _k(52.5, dt) * j9
            q9r = q9 * rir
            q11r = _k(-472.5, dt) * j9 * inv2 * rir
            # tm[p] = tr delta_ab + 2 I_ab for the pair slot p = (a, b)
            tm = ti.Vector([_k(2.0, dt) * mom[p] + tr if ti.static(_E2[p] != 0.0) else _k(2.0, dt) * mom[p]
                            for p in ti.static(range(6))])
            for k in ti.static(range(6)):
                if ti.static(not traceless or _FREE2[k]):
                    a, b = ti.static(SYM2[k][0], SYM2[k][1])
                    s7 = _k(2.0, dt) * r[a] * ir[b] + _k(2.0, dt) * r[b] * ir[a] + tr * y2[k]
                    if ti.static(_E2[k] != 0.0):
                        s7 += rir
                    a1[k] += q9r * y2[k] + q7 * s7 + q5 * tm[k]
            for k in ti.static(range(10)):
                if ti.static(not traceless or _FREE3[k]):
                    # 1/2 I_jk D_jkilm for (i, l, m) = SYM3[k], per unit of the moments (see the docstring)
                    i, l, mm = ti.static(SYM3[k][0], SYM3[k][1], SYM3[k][2])
                    s9 = tr * y3[k] + _k(2.0, dt) * (ir[i] * y2[_PAIR[l][mm]] + ir[l] * y2[_PAIR[i][mm]]
                                                     + ir[mm] * y2[_PAIR[i][l]])
                    if ti.static(i == l or i == mm or l == mm):
                        s9 += rir * _delta_sum(r, i, l, mm, dt)
                    s7 = tm[_PAIR[l][mm]] * r[i] + tm[_PAIR[i][mm]] * r[l] + tm[_PAIR[i][l]] * r[mm]
                    if ti.static(i == l or i == mm or l == mm):
                        s7 += _k(2.0, dt) * _delta_sum(ir, i, l, mm, dt)
                    a2[k] += q11r * y3[k] + q9 * s9 + q7 * s7
        loc += ti.Vector([p0] + [a0[d] for d in ti.static(range(3))] + [a1[q] for q in ti.static(range(6))]
                         + [a2[q] for q in ti.static(range(10))] + [a3[q] for q in ti.static(range(15))]
                         + [a4[q] for q in ti.static(range(21))])
    if ti.static(traceless):
        # eps = 0: the D tensors of 1/r are traceless, so are A1 ... A4 and their sums over the nodes; the
        # loop summed the 2n + 1 components with at most one z index (the others are not summed there), the
        # rest follow from the trace: T_..zz = -(T_..xx + T_..yy)
        for k, kx, ky in ti.static(_TL2):
            loc[4 + k] = -(loc[4 + kx] + loc[4 + ky])
        for k, kx, ky in ti.static(_TL3):
            loc[10 + k] = -(loc[10 + kx] + loc[10 + ky])
        for k, kx, ky in ti.static(_TL4):
            loc[20 + k] = -(loc[20 + kx] + loc[20 + ky])
        for k, kx, ky in ti.static(_TL5):
            loc[35 + k] = -(loc[35 + kx] + loc[35 + ky])
    return loc


@ti.func
def _m2l_blocked(lrow: ti.template(), lnext: ti.template(), blk, pos, cnt, block, cx, cy, cz,
                 wnode: ti.template(), wmom: ti.template(), eps2, quad: ti.template(), traceless: ti.template(),
                 inv_l, inv_m, dt: ti.template()):
    """:func:`_m2l` of the next cnt nodes of a local list, from position ``pos`` of its block ``blk`` on
    (lrow[blk LBLOCK + pos], ..., the blocks linked by lnext: see :func:`_push_row`), summed in consecutive
    runs of ``block`` nodes: each run from zero, the runs added in order (the summation order of the walk's
    former local list of ``block`` entries, summed into the expansion whenever full).  A run that crosses
    into the next block goes on there, its sum carried over.  Returns the coefficients and the list
    position after the nodes."""
    loc = ti.Vector([0.0 for _ in ti.static(range(L_COLS))], dt=dt)
    for k in range((cnt + block - 1) // block):
        part = ti.Vector([0.0 for _ in ti.static(range(L_COLS))], dt=dt)
        rem = ti.min(block, cnt - k * block)
        while rem > 0:
            if pos == LBLOCK:
                blk = lnext[blk]
                pos = 0
            seg = ti.min(rem, LBLOCK - pos)
            part = _m2l(part, lrow, blk * LBLOCK + pos, seg, cx, cy, cz, wnode, wmom, eps2, quad, traceless,
                        inv_l, inv_m, dt)
            pos += seg
            rem -= seg
        loc += part
    return loc, blk, pos


@ti.func
def _l2p(loc, lo, hi, cx, cy, cz, xs: ti.template(), asort: ti.template(), inv_l, a_fac, p_fac,
         dt: ti.template(), with_pot: ti.template()):
    """Add the local expansion ``loc`` (see :func:`_m2l`) about c, evaluated at each particle lo..hi-1, to its
    row of ``asort``: a_i = A0_i + A1_ij y_j + 1/2 A2_ijk y_j y_k + 1/6 A3_ijkl y_j y_k y_l
    + 1/24 A4_ijklm y_j y_k y_l y_m and phi = P0 - A0.y - 1/2 A1.yy - 1/6 A2.yyy - 1/24 A3.yyyy
    - 1/120 A4.yyyyy, y = x - c (full symmetric sums as sums over sorted index tuples times multiplicity).
    In the interactions' precision dt: with f32, y in units of l and the result times M/l^2 and M/l.
    ``with_pot`` False: the acceleration only."""
    for i in range(lo, hi):
        y = ti.Vector([_scaled(xs[i, 0] - cx, inv_l, dt), _scaled(xs[i, 1] - cy, inv_l, dt),
                       _scaled(xs[i, 2] - cz, inv_l, dt)])
        y2 = ti.Vector([y[SYM2[k][0]] * y[SYM2[k][1]] for k in ti.static(range(6))])
        y3 = ti.Vector([y[SYM3[k][0]] * y[SYM3[k][1]] * y[SYM3[k][2]] for k in ti.static(range(10))])
        y4 = ti.Vector([y3[_S3[SYM4[k][:3]]] * y[SYM4[k][3]] for k in ti.static(range(15))])
        a = ti.Vector([0.0, 0.0, 0.0], dt=dt)
        for d in ti.static(range(3)):
            s1 = _k(0.0, dt)
            for u in ti.static(range(3)):
                s1 += loc[4 + _C2[d][u][0]] * y[u]
            s2 = _k(0.0, dt)
            for u in ti.static(range(6)):
                s2 += _k(_C3[d][u][2], dt) * loc[10 + _C3[d][u][0]] * y2[u]
            s3 = _k(0.0, dt)
            for u in ti.static(range(10)):
                s3 += _k(_C4[d][u][2], dt) * loc[20 + _C4[d][u][0]] * y3[u]
            s4 = _k(0.0, dt)
            for u in ti.static(range(15)):
                s4 += _k(_C5[d][u][2], dt) * loc[35 + _C5[d][u][0]] * y4[u]
            a[d] = loc[1 + d] + s1 + _k(0.5, dt) * s2 + s3 / _k(6.0, dt) + s4 / _k(24.0, dt)
        q1 = _k(0.0, dt)
        for d in ti.static(range(3)):
            q1 += loc[1 + d] * y[d]
        q2 = _k(0.0, dt)
        for k in ti.static(range(6)):
            q2 += _k(_P2[k], dt) * loc[4 + k] * y2[k]
        q3 = _k(0.0, dt)
        for k in ti.static(range(10)):
            q3 += _k(_P3[k], dt) * loc[10 + k] * y3[k]
        q4 = _k(0.0, dt)
        for k in ti.static(range(15)):
            q4 += _k(_P4[k], dt) * loc[20 + k] * y4[k]
        q5 = _k(0.0, dt)
        for k in ti.static(range(21)):
            q5 += _k(_P5[k], dt) * loc[35 + k] * y4[_S4[SYM5[k][:4]]] * y[SYM5[k][4]]
        phi = loc[0] - q1 - _k(0.5, dt) * q2 - q3 / _k(6.0, dt) - q4 / _k(24.0, dt) - q5 / _k(120.0, dt)
        asort[i, 0] = asort[i, 0] + _unscaled(a[0], a_fac, dt)
        asort[i, 1] = asort[i, 1] + _unscaled(a[1], a_fac, dt)
        asort[i, 2] = asort[i, 2] + _unscaled(a[2], a_fac, dt)
        if ti.static(with_pot):
            asort[i, 3] = asort[i, 3] + _unscaled(phi, p_fac, dt)


# Iterations per chunk of the walk's outer loop on the CPU (see walk_kernel): Taichi's CPU range-for makes
# tasks of max(512, min(1024, N / (32 threads))) iterations, so 1024 puts one chunk in each task.
CPU_GRAIN = 1024
# Rows per block of the walk's local lists (see _push_row).
LBLOCK = 1024


@ti.func
def _push_row(lrow: ti.template(), lnext: ti.template(), lpool: ti.template(), blk, pos, row):
    """Append the DFS row ``row`` to a chunk's local list, position ``pos`` of its block ``blk`` (block k
    holds lrow[k LBLOCK : (k+1) LBLOCK]); returns the new (blk, pos).  A full block is followed by the next
    free one of the pool (lpool[0]: blocks handed out; lnext[blk] links them); when the pool (lnext.shape[0]
    blocks) runs out, blk = -1 and nothing more is written (the walk's count of local terms shows the
    caller how many blocks it needs).  Where a chunk's blocks lie depends on the thread timing, what they
    hold does not."""
    if pos == LBLOCK and blk >= 0:
        nxt = ti.atomic_add(lpool[0], 1)
        if nxt < lnext.shape[0]:
            lnext[blk] = nxt
            blk = nxt
        else:
            blk = -1
        pos = 0
    if blk >= 0:
        lrow[blk * LBLOCK + pos] = row
        pos += 1
    return blk, pos


@ti.kernel
def walk_kernel(n: ti.i32, nsb: ti.i32, nchunk: ti.i32, mcap: ti.i32, pcap: ti.i32, xs: ti.types.ndarray(),
                ms: ti.types.ndarray(), hs: ti.types.ndarray(), brow: ti.types.ndarray(),
                bfirst: ti.types.ndarray(), sbrow: ti.types.ndarray(), sbb: ti.types.ndarray(),
                pend: ti.types.ndarray(), qcap: ti.i32, group_size: ti.i32, pend_rad: float,
                skip: ti.types.ndarray(), lo_row: ti.types.ndarray(),
                wnode: ti.types.ndarray(), wmom: ti.types.ndarray(), mlist: ti.types.ndarray(),
                plist: ti.types.ndarray(), pidx: ti.types.ndarray(), slist: ti.types.ndarray(),
                sidx: ti.types.ndarray(), sub: ti.i32, lrow: ti.types.ndarray(), lnext: ti.types.ndarray(),
                lpool: ti.types.ndarray(), lcount_s: ti.types.ndarray(), lcount_b: ti.types.ndarray(),
                theta_l: float, leaf_size: ti.i32, eps2: float, mode: ti.template(), quad: ti.template(),
                asort: ti.types.ndarray(), stats: ti.types.ndarray(), grain: ti.template(), dt: ti.template(),
                with_pot: ti.template()):
    """Two-level group walk with local expansions: per super-bucket S a walk that collects the far field of
    S into one local expansion and leaves the rest of the tree to its buckets as a list of DFS row ranges;
    per bucket B of S a walk of those ranges that lists the nodes of B's local expansion and builds an
    interaction list, which every particle of B then sums; the expansions are summed and evaluated
    afterwards, by :func:`local_kernel`.

    Super-bucket S (the largest nodes with at most SUPER_SIZE particles, box [s_lo, s_hi], centre c_S =
    box centre, radius r_S = half its diagonal, largest smoothing length h_S), walked from the root: a node
    (com, radius r_node about its com, see W_RAD) with |com - c_S| theta_L > r_node + r_S whose box inflated
    by h_S + h_max(node) is disjoint from S's box goes into S's local expansion (its M2L term, :func:`_m2l`,
    is summed by :func:`local_kernel`; the expansion converges for every target in S and no pair is within
    the softening support).  A node that is not, but has at most ``group_size`` particles, or
    r_node <= ``pend_rad`` r_S, or is a multipole for the whole of S (the criterion below on S's box, which
    then holds for each bucket of S), is *pending*: its row range [row, skip) is left to the buckets
    (adjacent ranges merged).  Any other node is opened.  ``qcap`` ranges per chunk; when they run out, the
    last one is the rest of the tree from the current row (any remaining rows are a valid walk range), so
    any walk fits.

    Bucket B (box [b_lo, b_hi], centre c_B, radius r_B, h_B), walked over S's pending ranges in order: a
    node goes into B's local expansion by the same criterion with (c_B, r_B, h_B); else it is accepted as a
    multipole for every particle of B when the distance from the node's com to B's box exceeds r_open =
    l/theta + |com - centre| (so it does for each particle: the per-particle Barnes-Hut criterion holds a
    fortiori) *and* the box is disjoint from the node's box inflated by h_B + h_max(node) (kernel softening:
    every pair is then beyond 2 h_ij, where the Newtonian multipole is exact in the softening).  The
    particles of an opened node with at most ``leaf_size`` particles go to the list one by one, summed pair
    by pair (softened), self pair left out.  An accepted node's com, mass and second moment are copied into
    the list, so the evaluation streams contiguous memory (see :func:`_flush`).  The nodes of S's and B's
    local expansions are only listed, by their DFS rows, in the chunk's local list (``lrow``: blocks of
    LBLOCK rows from a pool, linked by ``lnext``, see :func:`_push_row`; lcount_s[S], lcount_b[B] rows per
    group, the groups in walk order); :func:`local_kernel` then sums their M2L terms and adds B's and S's
    expansions to each particle of B (:func:`_l2p`).  The M2L is large code (the fifth-order derivative
    tensors) and compiles once there: inlined into this kernel (four times, as before) it took about 4/5
    of its compile time.  Every node of the tree thus acts on every particle exactly once, through S's
    expansion, B's, B's multipole list or B's pair list.  theta_L = 0: no local expansions (S's walk only
    splits the tree), the single-level group walk with the same interactions.

    The super-buckets are split into ``nchunk`` contiguous chunks, one per outer (parallel) iteration, each
    with its own list scratch (``mcap`` multipole and ``pcap`` particle columns); a list that fills up is
    evaluated and emptied (so any walk fits).  Each bucket accumulates into its own rows of ``asort``
    (sorted order, columns a_x a_y a_z phi, per G) in a fixed order: a bucket's result depends neither on
    the others nor on the thread count (bit-reproducible).  With group size 1 every bucket is one particle:
    the classical per-particle walk.  stats[c] = (multipole, pair, local, kernel-pair) interactions summed by
    chunk c (the self pair counted; local: node-to-expansion terms of S's and B's, the rows of the chunk's
    local list, written only while the pool lasts: the caller checks that they fit).
    ``sbb[s] .. sbb[s+1]-1`` are the buckets of super-bucket s.

    ``dt``: the interactions' precision (TreeGravity's interaction_precision).  With f32 every list entry
    is written as an offset from its bucket's box centre in the walk's units, lengths in l (the root box's
    largest side) and masses in M (the root's mass), see :func:`_units`; the sums are made in f32 and added
    to ``asort`` times M/l^2 and M/l.  The walk's decisions stay in the runtime's precision (f64).

    ``grain``: the outer loop runs over nchunk x grain iterations of which every grain-th walks chunk
    t / grain.  Taichi's CPU backend gives each thread-pool task at least 512 consecutive iterations of a
    parallel loop (measured on Taichi 1.7.4: a loop of <= 512 iterations runs on one thread, whatever
    ``ti.loop_config``), so a loop over 128 chunks was serial; with grain = CPU_GRAIN (1024) every task
    holds one chunk and the threads share the chunks dynamically.  grain = 1 on CUDA.

    ``with_pot`` (compile time): False leaves the potential column of ``asort`` at zero and compiles every
    potential term out of the sums (:func:`_flush`), as a code that returns only accelerations does
    (pytreegrav's ``Accel``); the accelerations are those of the full walk to round-off (the compiler
    contracts the shared sub-expressions differently), not bit-identical to them.
    """
    end = 2 * n - 1
    tl2 = theta_l * theta_l
    inv_l, inv_m, a_fac, p_fac = _units(wnode)
    lpool[0] = nchunk                      # blocks 0 .. nchunk-1 are the chunks' first local-list blocks
    for t in range(nchunk * grain):
        if t % grain != 0:
            continue
        c = t // grain
        mbase = c * mcap
        pbase = c * pcap
        lblk = c                           # this chunk's local lists: current block and position in it
        lpos = 0
        qbase = c * qcap
        n_mult = ti.i64(0)
        n_pair = ti.i64(0)
        n_loc = ti.i64(0)
        n_soft = ti.i64(0)
        for sb in range(c * nsb // nchunk, (c + 1) * nsb // nchunk):
            # -- phase 0, the super-bucket S: its local expansion and the pending ranges of its buckets
            sr = sbrow[sb]
            sup_s = 0.0
            if ti.static(mode == KERNEL):
                sup_s = wnode[sr, W_HMAX]
            slo = ti.Vector([wnode[sr, W_BOX + 0], wnode[sr, W_BOX + 1], wnode[sr, W_BOX + 2]])
            shi = ti.Vector([wnode[sr, W_BOX + 3], wnode[sr, W_BOX + 4], wnode[sr, W_BOX + 5]])
            scen = 0.5 * (slo + shi)
            r_s = 0.5 * (shi - slo).norm()
            r_pend = pend_rad * r_s
            nl = 0
            npend = 0
            cur = 0
            while cur < end:
                nxt = skip[cur]
                if npend == qcap - 1:                  # last slot: the rest of the tree, unresolved
                    pend[qbase + npend, 0] = cur
                    pend[qbase + npend, 1] = end
                    npend += 1
                    break
                cnt = (nxt - cur + 1) // 2
                local = False
                if cnt > 1:
                    com = ti.Vector([wnode[cur, W_COM], wnode[cur, W_COM + 1], wnode[cur, W_COM + 2]])
                    dc = com - scen
                    rr = wnode[cur, W_RAD] + r_s
                    if dc.dot(dc) * tl2 > rr * rr:
                        local = _clear_of(slo, shi, sup_s, cur, wnode, mode)
                    if local:
                        lblk, lpos = _push_row(lrow, lnext, lpool, lblk, lpos, cur)
                        nl += 1
                pending = cnt <= group_size or wnode[cur, W_RAD] <= r_pend
                if not local and not pending:          # a multipole for every bucket of S: their walks decide
                    com = ti.Vector([wnode[cur, W_COM], wnode[cur, W_COM + 1], wnode[cur, W_COM + 2]])
                    gap = ti.max(slo - com, 0.0) + ti.max(com - shi, 0.0)
                    pending = gap.dot(gap) > wnode[cur, W_ROPEN2]
                if local:
                    cur = nxt
                elif pending:
                    if npend > 0 and pend[qbase + npend - 1, 1] == cur:
                        pend[qbase + npend - 1, 1] = nxt      # adjacent to the last range: extend it
                    else:
                        pend[qbase + npend, 0] = cur
                        pend[qbase + npend, 1] = nxt
                        npend += 1
                    cur = nxt
                else:
                    cur += 1
            lcount_s[sb] = nl
            n_loc += nl
            for b in range(sbb[sb], sbb[sb + 1]):
                # -- phases 1 and 2, a bucket B of S: walk of the pending ranges, then the lists
                br = brow[b]
                lo = bfirst[b]
                hi = lo + (skip[br] - br + 1) // 2
                sup_b = 0.0
                if ti.static(mode == KERNEL):
                    sup_b = wnode[br, W_HMAX]
                blo = ti.Vector([wnode[br, W_BOX + 0], wnode[br, W_BOX + 1], wnode[br, W_BOX + 2]])
                bhi = ti.Vector([wnode[br, W_BOX + 3], wnode[br, W_BOX + 4], wnode[br, W_BOX + 5]])
                for i in range(lo, hi):
                    for q in ti.static(range(4)):
                        asort[i, q] = 0.0
                cen = 0.5 * (blo + bhi)
                r_b = 0.5 * (bhi - blo).norm()
                nm = 0
                npr = 0
                nl = 0
                for iq in range(npend):
                    cur = pend[qbase + iq, 0]
                    qend = pend[qbase + iq, 1]
                    while cur < qend:
                        nxt = skip[cur]
                        cnt = (nxt - cur + 1) // 2
                        com = ti.Vector([wnode[cur, W_COM], wnode[cur, W_COM + 1], wnode[cur, W_COM + 2]])
                        accept = False
                        local = False
                        if cnt > 1:
                            dc = com - cen
                            rr = wnode[cur, W_RAD] + r_b
                            local = dc.dot(dc) * tl2 > rr * rr
                            gap = ti.max(blo - com, 0.0) + ti.max(com - bhi, 0.0)
                            if local or gap.dot(gap) > wnode[cur, W_ROPEN2]:
                                accept = _clear_of(blo, bhi, sup_b, cur, wnode, mode)
                            local = local and accept
                        if local:
                            lblk, lpos = _push_row(lrow, lnext, lpool, lblk, lpos, cur)
                            nl += 1
                            cur = nxt
                        elif accept:
                            if nm == mcap:
                                _flush(mbase, pbase, nm, 0, lo, hi, xs, hs, mlist, plist, pidx, slist, sidx, sub, eps2,
                                       mode, quad, asort, cen, inv_l, a_fac, p_fac, dt, with_pot)
                                n_mult += nm * (hi - lo)
                                nm = 0
                            _put_node(mlist, mbase + nm, cur, com, wnode, wmom, quad, cen, inv_l, inv_m, dt)
                            nm += 1
                            cur = nxt
                        elif cnt <= leaf_size:
                            if npr + cnt > pcap:
                                r1, r2 = _flush(mbase, pbase, 0, npr, lo, hi, xs, hs, mlist, plist, pidx, slist, sidx,
                                                sub, eps2, mode, quad, asort, cen, inv_l, a_fac, p_fac, dt,
                                                with_pot)
                                n_soft += r1
                                n_pair += r2
                                npr = 0
                            jlo = lo_row[cur]
                            for j in range(jlo, jlo + cnt):
                                e = pbase + npr
                                for d in ti.static(range(3)):
                                    plist[d, e] = _rel(xs[j, d], cen[d], inv_l, dt)
                                plist[3, e] = _scaled(ms[j], inv_m, dt)
                                plist[4, e] = _scaled(hs[j], inv_l, dt)
                                pidx[e] = j
                                npr += 1
                            cur = nxt
                        else:
                            cur += 1
                r1, r2 = _flush(mbase, pbase, nm, npr, lo, hi, xs, hs, mlist, plist, pidx, slist, sidx, sub, eps2,
                                mode, quad, asort, cen, inv_l, a_fac, p_fac, dt, with_pot)
                n_mult += nm * (hi - lo)
                n_soft += r1
                n_pair += r2
                lcount_b[b] = nl
                n_loc += nl
        stats[c, 0] = n_mult
        stats[c, 1] = n_pair
        stats[c, 2] = n_loc
        stats[c, 3] = n_soft


@ti.kernel
def local_kernel(nsb: ti.i32, nchunk: ti.i32, xs: ti.types.ndarray(), brow: ti.types.ndarray(),
                 bfirst: ti.types.ndarray(), sbrow: ti.types.ndarray(), sbb: ti.types.ndarray(),
                 skip: ti.types.ndarray(), wnode: ti.types.ndarray(), wmom: ti.types.ndarray(),
                 lrow: ti.types.ndarray(), lnext: ti.types.ndarray(), lcount_s: ti.types.ndarray(),
                 lcount_b: ti.types.ndarray(), block: ti.i32, eps2: float, quad: ti.template(),
                 asort: ti.types.ndarray(), grain: ti.template(), traceless: ti.template(), dt: ti.template(),
                 with_pot: ti.template()):
    """The local expansions of a walk (:func:`walk_kernel`): per super-bucket S and per bucket B of S, the
    multipole-to-local terms of the nodes the walk put into their lists (:func:`_m2l`, summed in blocks of
    ``block`` nodes: :func:`_m2l_blocked`), then each particle of B adds B's expansion and S's, in that
    order, to its row of ``asort`` (:func:`_l2p`).

    The walk leaves, per chunk c, the DFS rows of those nodes in its local list (block c of ``lrow`` first,
    then the blocks linked by ``lnext``), group after group in the walk's order (S, its buckets, the next
    super-bucket, ...), lcount_s[S] and lcount_b[B] of them per group; every list must be complete (the
    walk's pool large enough).  The chunks, their iterations (``grain``) and the order of every sum (each
    bucket's asort row: the walk's lists, then B's expansion, then S's) are those of the former walk that
    summed its expansions itself, so the result does not depend on the thread count.  ``traceless``
    (eps = 0): the M2L sums only the independent components of the traceless coefficients (see
    :func:`_m2l`; equal to the full sums to round-off, <= 5e-16 of the largest force at 1e5 particles, so
    no longer the former walk's bits without fast math).  A kernel of its own so that ``_m2l`` is compiled
    once: the walk compiled in 33 s with the M2L inlined, now in 6.4 s plus 3.7 s for this kernel (offline
    cache off; 2.1 s instead of 3.7 s at a process start with the cache; benchmarks/gravity_ab_split.py).
    ``dt``: the interactions' precision, as in the walk (:func:`_m2l`, :func:`_l2p`; with f32 the
    expansions are summed and evaluated in the walk's units, :func:`_units`).  ``with_pot``: as in the walk
    (False: the L2P evaluates the acceleration only, and the expansions' potential coefficient is unused).
    """
    inv_l, inv_m, a_fac, p_fac = _units(wnode)
    for t in range(nchunk * grain):
        if t % grain != 0:
            continue
        c = t // grain
        blk = c
        pos = 0
        for sb in range(c * nsb // nchunk, (c + 1) * nsb // nchunk):
            sr = sbrow[sb]
            slo = ti.Vector([wnode[sr, W_BOX + 0], wnode[sr, W_BOX + 1], wnode[sr, W_BOX + 2]])
            shi = ti.Vector([wnode[sr, W_BOX + 3], wnode[sr, W_BOX + 4], wnode[sr, W_BOX + 5]])
            scen = 0.5 * (slo + shi)
            ns = lcount_s[sb]
            sloc = ti.Vector([0.0 for _ in ti.static(range(L_COLS))], dt=dt)
            for g in range(sbb[sb] - 1, sbb[sb + 1]):
                # g = sbb[sb] - 1: S itself, then its buckets; one inlined M2L for both
                row = sr
                cnt = ns
                if g >= sbb[sb]:
                    row = brow[g]
                    cnt = lcount_b[g]
                blo = ti.Vector([wnode[row, W_BOX + 0], wnode[row, W_BOX + 1], wnode[row, W_BOX + 2]])
                bhi = ti.Vector([wnode[row, W_BOX + 3], wnode[row, W_BOX + 4], wnode[row, W_BOX + 5]])
                cen = 0.5 * (blo + bhi)
                loc, blk, pos = _m2l_blocked(lrow, lnext, blk, pos, cnt, block, cen[0], cen[1], cen[2], wnode, wmom,
                                             eps2, quad, traceless, inv_l, inv_m, dt)
                if g < sbb[sb]:
                    sloc = loc
                else:
                    lo = bfirst[g]
                    hi = lo + (skip[row] - row + 1) // 2
                    if cnt > 0:
                        _l2p(loc, lo, hi, cen[0], cen[1], cen[2], xs, asort, inv_l, a_fac, p_fac, dt,
                             with_pot)
                    if ns > 0:
                        _l2p(sloc, lo, hi, scen[0], scen[1], scen[2], xs, asort, inv_l, a_fac, p_fac, dt,
                             with_pot)


@ti.kernel
def scatter_kernel(n: ti.i32, ms: ti.types.ndarray(), perm: ti.types.ndarray(), G: float,
                   asort: ti.types.ndarray(), acc: ti.types.ndarray(), pot: ti.types.ndarray(),
                   eblock: ti.types.ndarray(), energy: ti.types.ndarray()):
    """acc, pot in the caller's order (times G), and W = 1/2 sum m_i pot_i summed in fixed blocks of
    ENERGY_BLOCK sorted particles, then over the blocks in order: no atomics, the same bits for any
    thread count."""
    nblk = (n + ENERGY_BLOCK - 1) // ENERGY_BLOCK
    for blk in range(nblk):
        s = 0.0
        for i in range(blk * ENERGY_BLOCK, ti.min(n, (blk + 1) * ENERGY_BLOCK)):
            o = perm[i]
            for d in ti.static(range(3)):
                acc[o, d] = G * asort[i, d]
            pot[o] = G * asort[i, 3]
            s += ms[i] * asort[i, 3]
        eblock[blk] = s
    ti.loop_config(serialize=True)
    for _ in range(1):
        s = 0.0
        for blk in range(nblk):
            s += eblock[blk]
        energy[0] = 0.5 * G * s


@ti.kernel
def scatter_acc_kernel(n: ti.i32, perm: ti.types.ndarray(), G: float, asort: ti.types.ndarray(),
                       acc: ti.types.ndarray()):
    """acc in the caller's order (times G): :func:`scatter_kernel` for a walk without the potential."""
    for i in range(n):
        o = perm[i]
        for d in ti.static(range(3)):
            acc[o, d] = G * asort[i, d]
