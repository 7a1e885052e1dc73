"""The compiled priority-queue edge collapse of :func:`kinskel.simplify.decimate` (imports numba: load
this module only for meshes above the vertex budget).

The mesh is held as faces (m, 3) that are renamed in place and a flag per dead face; every vertex keeps
a linked list of its corners (corner 3 f + k is corner k of face f), to which the corners of a vertex
collapsed into it are appended; corners of dead faces are unlinked when a list is next walked. The
queue is a binary heap of (cost, vertex, target, stamp): a vertex's entry is stale once its stamp has
moved on, and the heap is compacted when it fills. Every vertex's cheapest collapse is kept as its ring
changes: after u collapses onto w (w does not move), a neighbour of u whose cheapest was not u compares
it with w alone, and w compares its own with u's neighbours; only one whose cheapest was u walks its
ring again (about 6 ring walks per collapse before, 2 now). A cheapest collapse that grows dearer leaves
the vertex's entry in the queue, to be queued again at its cost when it leaves (a lazy increase: the
order of the collapses is the same, with about half the heap's entries).
"""

from __future__ import annotations

import numpy as np

from ._numba import load

numba = load()
_jit = numba.njit(cache=True, nogil=True)

__all__ = ["collapse"]


@_jit
def _ring(u, F, dead, head, tail, nxt, mark, token, out):  # pragma: no cover - compiled
    # u's neighbours into out[:k], k returned (-1: more than out holds); u's corners on dead faces are
    # unlinked on the way, so that a list stays about as long as the vertex's star
    k, prev, c = 0, -1, head[u]
    while c >= 0:
        f = c // 3
        if dead[f]:
            c = nxt[c]
            if prev < 0:
                head[u] = c
            else:
                nxt[prev] = c
            if c < 0:
                tail[u] = prev
            continue
        j = c - 3 * f
        for s in range(1, 3):
            w = F[f, (j + s) % 3]
            if mark[w] != token:
                mark[w] = token
                if k == len(out):
                    return -1
                out[k] = w
                k += 1
        prev, c = c, nxt[c]
    return k


@_jit
def _turns(P, u, w, b, d, min_cos):  # pragma: no cover - compiled
    # the face (u, b, d) turns over, or by more than acos(min_cos), when u moves onto w (scalars only: an
    # array made here would cost more than the test)
    ax, ay, az = P[b, 0] - P[u, 0], P[b, 1] - P[u, 1], P[b, 2] - P[u, 2]
    bx, by, bz = P[d, 0] - P[u, 0], P[d, 1] - P[u, 1], P[d, 2] - P[u, 2]
    cx, cy, cz = P[b, 0] - P[w, 0], P[b, 1] - P[w, 1], P[b, 2] - P[w, 2]
    ex, ey, ez = P[d, 0] - P[w, 0], P[d, 1] - P[w, 1], P[d, 2] - P[w, 2]
    n0, n1, n2 = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    m0, m1, m2 = cy * ez - cz * ey, cz * ex - cx * ez, cx * ey - cy * ex
    dot = n0 * m0 + n1 * m1 + n2 * m2
    squares = (n0 * n0 + n1 * n1 + n2 * n2) * (m0 * m0 + m1 * m1 + m2 * m2)
    return dot <= 0 or dot * dot <= min_cos * min_cos * squares


@_jit
def _no_flip(u, w, P, F, dead, head, nxt, min_cos):  # pragma: no cover - compiled
    # moving u onto w turns none of u's surviving faces over
    c = head[u]
    while c >= 0:
        f = c // 3
        j = c - 3 * f
        b, d = F[f, (j + 1) % 3], F[f, (j + 2) % 3]
        if not dead[f] and b != w and d != w and _turns(P, u, w, b, d, min_cos):
            return False
        c = nxt[c]
    return True


@_jit
def _cost(u, w, P, Q, weight):  # pragma: no cover - compiled
    # squared length, plus ``weight`` times the mean squared distance of w to the planes of both stars
    x, y, z = P[w, 0], P[w, 1], P[w, 2]
    dx, dy, dz = P[u, 0] - x, P[u, 1] - y, P[u, 2] - z
    if weight == 0:  # the quadrics are not read: two rows of (n, 10) float64 per cost, far apart
        return dx * dx + dy * dy + dz * dz
    error = 0.0
    area = 0.0
    for v in (u, w):
        q = Q[v]
        error += (q[0] * x * x + 2 * q[1] * x * y + 2 * q[2] * x * z + 2 * q[3] * x + q[4] * y * y
                  + 2 * q[5] * y * z + 2 * q[6] * y + q[7] * z * z + 2 * q[8] * z + q[9])
        area += q[0] + q[4] + q[7]
    return dx * dx + dy * dy + dz * dz + weight * max(error, 0.0) / max(area, 1e-300)


@_jit
def _push(hc, hu, hw, hs, size, c, u, w, s):  # pragma: no cover - compiled
    i = size
    while i > 0:  # sift up; ties by vertex, so that the order is fixed
        p = (i - 1) // 2
        if hc[p] < c or (hc[p] == c and hu[p] <= u):
            break
        hc[i], hu[i], hw[i], hs[i] = hc[p], hu[p], hw[p], hs[p]
        i = p
    hc[i], hu[i], hw[i], hs[i] = c, u, w, s
    return size + 1


@_jit
def _sift_down(hc, hu, hw, hs, size, i):  # pragma: no cover - compiled
    c, u, w, s = hc[i], hu[i], hw[i], hs[i]
    while True:
        k = 2 * i + 1
        if k >= size:
            break
        if k + 1 < size and (hc[k + 1] < hc[k] or (hc[k + 1] == hc[k] and hu[k + 1] < hu[k])):
            k += 1
        if c < hc[k] or (c == hc[k] and u <= hu[k]):
            break
        hc[i], hu[i], hw[i], hs[i] = hc[k], hu[k], hw[k], hs[k]
        i = k
    hc[i], hu[i], hw[i], hs[i] = c, u, w, s


@_jit
def _compact(hc, hu, hw, hs, size, stamp, alive, local):  # pragma: no cover - compiled
    # drop the stale entries (at most one per vertex is left) and restore the heap
    k = 0
    for i in range(size):
        if alive[local[int(hu[i])]] and hs[i] == stamp[local[int(hu[i])]]:
            hc[k], hu[k], hw[k], hs[k] = hc[i], hu[i], hw[i], hs[i]
            k += 1
    for i in range(k // 2 - 1, -1, -1):
        _sift_down(hc, hu, hw, hs, k, i)
    return k


@_jit
def _valid(u, w, k, around_u, P, F, dead, head, tail, nxt, mark, tok, around_w, min_cos):  # pragma: no cover
    # the link condition (u and w share exactly the two vertices opposite their edge, and are not the two
    # degree-3 vertices of a tetrahedron-like star), then no face turned over
    tok[0] += 1
    kw = _ring(w, F, dead, head, tail, nxt, mark, tok[0], around_w)
    if kw < 0 or (k == 3 and kw == 3):
        return False
    common = 0
    for i in range(k):
        if around_u[i] != w and mark[around_u[i]] == tok[0]:
            common += 1
    return common == 2 and _no_flip(u, w, P, F, dead, head, nxt, min_cos)


@_jit
def _best(u, P, Q, weight, F, dead, head, tail, nxt, mark, tok, around_u, around_w, costs,
          min_cos, check):  # pragma: no cover - compiled
    # u's cheapest collapse: (cost, target), target -1 when none; with ``check``, the cheapest allowed
    # (else it is checked when it leaves the queue: most never do, outbid by a neighbour's)
    tok[0] += 1
    k = _ring(u, F, dead, head, tail, nxt, mark, tok[0], around_u)
    if k < 0:
        return np.inf, -1
    for i in range(k):
        costs[i] = _cost(u, around_u[i], P, Q, weight)
    for _ in range(k):  # cheapest first; usually the first is allowed
        i = np.argmin(costs[:k])
        if costs[i] == np.inf:
            break
        w = around_u[i]
        if not check or _valid(u, w, k, around_u, P, F, dead, head, tail, nxt, mark, tok, around_w, min_cos):
            return costs[i], w
        costs[i] = np.inf
    return np.inf, -1


@_jit
def _merge(u, w, F, dead, head, tail, nxt):  # pragma: no cover - compiled
    # u's faces that hold w die, the others take w; u's corners join w's list
    c = head[u]
    while c >= 0:
        f = c // 3
        if not dead[f]:
            j = c - 3 * f
            if F[f, (j + 1) % 3] == w or F[f, (j + 2) % 3] == w:
                dead[f] = True
            else:
                F[f, j] = w
        c = nxt[c]
    if head[u] >= 0:
        if tail[w] >= 0:
            nxt[tail[w]] = head[u]
        else:
            head[w] = head[u]
        tail[w] = tail[u]
    head[u] = tail[u] = -1


@_jit
def _requeue(x, c, t, queued, queued_cost, keyed, stamp, hc, hu, hw, hs, size, alive, key,
             local):  # pragma: no cover - compiled
    # x's cheapest collapse is now (c, t): queued when it is cheaper than x's entry in the queue, else
    # x's entry is queued again at its cost when it leaves (a lazy increase: most costs only rise)
    if t == queued[x] and c == queued_cost[x]:
        return size
    queued[x], queued_cost[x] = t, c
    if c >= keyed[x]:
        return size
    stamp[x] += 1
    keyed[x] = c
    if t < 0:
        return size
    if size + 1 >= len(hc):
        size = _compact(hc, hu, hw, hs, size, stamp, alive, local)
    return _push(hc, hu, hw, hs, size, c, key[x], t, stamp[x])


@_jit
def _corner_lists(F, n, corners):  # pragma: no cover - compiled
    # every vertex's corners as a linked list in the order of the input's corners (head, tail, next), the
    # vertices in a face, and a flag per face (none dead yet)
    m = len(F)
    # in F's integer type: int32 halves the lists that every ring walk reads at random
    head, tail, nxt = np.empty(n, F.dtype), np.empty(n, F.dtype), np.empty(3 * m, F.dtype)
    head[:], tail[:], nxt[:] = -1, -1, -1
    for i in range(3 * m - 1, -1, -1):
        c = corners[i]
        v = F[c // 3, c % 3]
        nxt[c] = head[v]
        head[v] = c
        if tail[v] < 0:
            tail[v] = c
    alive = np.zeros(n, dtype=np.bool_)
    for c in range(3 * m):
        alive[F[c // 3, c % 3]] = True
    return head, tail, nxt, alive, np.zeros(m, dtype=np.bool_)


@_jit
def collapse(P, F, movable, Q, budget, weight, min_cos, corners, key, local):  # pragma: no cover - compiled
    """Half-edge collapses, cheapest first, until ``budget`` vertices are left or none is allowed.

    P (n, 3) float64, F (m, 3) int32 or int64 (renamed in place), movable (n,) bool, Q (n, 10) float64
    quadrics (summed in place), in an order of the input's vertices and faces that keeps neighbours
    close in memory: corners (3 m,) the corner of every input corner, in the input's order (each
    vertex's ring is walked in that order), key (n,) the input vertex of each vertex (ties in cost go
    to the lowest) and local (n,) its inverse. Returns (alive (n,) bool, dead (m,) bool, parent (n,)
    int64: the vertex each collapsed into, itself when it stayed), in this numbering."""
    n = len(P)
    head, tail, nxt, alive, dead = _corner_lists(F, n, corners)
    parent, stamp, mark = np.arange(n), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    tok = np.zeros(1, dtype=np.int64)
    # each vertex's cheapest collapse, and the cost its entry in the queue was queued at (at most that)
    queued, queued_cost, keyed = np.full(n, -1), np.full(n, np.inf), np.full(n, np.inf)
    around_u, around_w, costs = np.empty(512, dtype=np.int64), np.empty(512, dtype=np.int64), np.empty(512)
    changed = np.empty(513, dtype=np.int64)
    cap = 2 * n + 1024
    # the queue's (cost, vertex, target, stamp) side by side, one cache line for two entries: a pop
    # sifts down through some 20 levels, most of them out of cache
    heap = np.empty((cap, 4))
    hc, hu, hw, hs = heap[:, 0], heap[:, 1], heap[:, 2], heap[:, 3]
    size, left = 0, alive.sum()
    for u in range(n):
        if movable[u] and alive[u]:
            c, w = _best(u, P, Q, weight, F, dead, head, tail, nxt, mark, tok, around_u, around_w, costs,
                         min_cos, False)
            queued[u], queued_cost[u], keyed[u] = w, c, c
            if w >= 0:
                size = _push(hc, hu, hw, hs, size, c, key[u], w, 0)
    while left > budget and size > 0:
        c, u, w, s = hc[0], local[int(hu[0])], int(hw[0]), hs[0]
        size -= 1
        hc[0], hu[0], hw[0], hs[0] = hc[size], hu[size], hw[size], hs[size]
        _sift_down(hc, hu, hw, hs, size, 0)
        if not alive[u] or s != stamp[u]:
            continue
        if w != queued[u] or c != queued_cost[u]:  # its cost rose after it was queued: queue it again
            stamp[u] += 1
            keyed[u] = queued_cost[u]
            if queued[u] >= 0:
                size = _push(hc, hu, hw, hs, size, queued_cost[u], key[u], queued[u], stamp[u])
            continue
        tok[0] += 1
        k = _ring(u, F, dead, head, tail, nxt, mark, tok[0], around_u)
        if not alive[w] or k < 0 or not _valid(u, w, k, around_u, P, F, dead, head, tail, nxt, mark, tok,
                                               around_w, min_cos):
            stamp[u] += 1
            c, w = _best(u, P, Q, weight, F, dead, head, tail, nxt, mark, tok, around_u, around_w, costs,
                         min_cos, True)
            queued[u], queued_cost[u], keyed[u] = w, c, c
            if w >= 0:
                size = _push(hc, hu, hw, hs, size, c, key[u], w, stamp[u])
            continue
        _merge(u, w, F, dead, head, tail, nxt)
        if weight > 0:
            for i in range(10):
                Q[w, i] += Q[u, i]
        alive[u], parent[u], left = False, w, left - 1
        stamp[u] += 1
        changed[0] = w
        if weight > 0:  # w's quadric changed: every neighbour's collapse onto w costs more
            tok[0] += 1
            k = _ring(w, F, dead, head, tail, nxt, mark, tok[0], around_w)
        else:  # w stayed put: only u's neighbours (now w's) changed rings
            around_w[:k] = around_u[:k]
        changed[1:max(k, 0) + 1] = around_w[:max(k, 0)]
        for i in range(max(k, 0) + 1):  # w and the vertices whose cheapest collapse may have changed
            x = changed[i]
            if not movable[x]:
                continue
            if weight > 0 or queued[x] == u or queued[x] < 0:
                c, t = _best(x, P, Q, weight, F, dead, head, tail, nxt, mark, tok, around_u, around_w,
                             costs, min_cos, False)
            else:  # its ring lost u, not its cheapest, and gained w (at w: u's neighbours)
                c, t = queued_cost[x], queued[x]
                for j in range(1, k + 1):
                    y = changed[j] if x == w else w
                    if y != x:
                        cost = _cost(x, y, P, Q, weight)
                        if cost < c:
                            c, t = cost, y
                    if x != w:
                        break
            size = _requeue(x, c, t, queued, queued_cost, keyed, stamp, hc, hu, hw, hs, size, alive, key,
                            local)
    return alive, dead, parent
