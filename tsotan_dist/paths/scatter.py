"""Space-utilisation guide paths for the flat LaCAM core ("scatter", Okumura, AAMAS 2024).

PIBT sends every robot down its own shortest path, so robots whose shortest paths cross or
share a corridor meet head-on and push each other about: the first solutions cost much more
than the bound on maps where there would be room to pass side by side. Before the search, each
robot gets a *guide path* to its first target: a path at most `MARGIN` steps longer than its
shortest one that meets the fewest other robots' guide paths (lexicographic: collisions first,
then length). Robots are planned one after another in a seeded shuffled order, each against
the paths of all the others (a collision table counts, per timestep and cell, the paths there);
passes repeat while the total number of collisions goes down (at least two, at most
`MAX_PASSES`). PIBT then tries the guide's next cell first, before its distance order
(`flatcore._pibt`), whenever the robot stands on its guide path and still heads for its first
target.

Each single-robot search is an A* over cells (each cell closed once, so a guide path visits a
cell at most once), keyed by (collisions, f = g + distance to the target); the collision cost of
a step is the paths entering its cell at its arrival time, a path that swaps with it, and
robots that have reached their target earlier and stay there. Everything is on flat integer
arrays in the subset numba compiles (`jit.compiled`), with the same integer arithmetic and the
core's xorshift generator, so the compiled and the plain runs give the same guides; the core
keeps them as a hash table ``agent * states + state -> next state`` (`flatcore.fill_guide`).
"""

from __future__ import annotations

import heapq
import sys
import types
from types import SimpleNamespace

import numpy as np

# Steps a guide path may take beyond the robot's shortest path (lacam3's default margin).
MARGIN = 10
# Passes over all robots at most (the search stops earlier once a pass removes no collision).
MAX_PASSES = 2
# The A* keys pack (collisions, f, state) into one int64: states and f below 2^21.
STATE_BITS = 21
F_BITS = 21
MASK32 = 0xFFFFFFFF


def _random(rng):
    x = rng[0]
    x ^= (x << 13) & MASK32
    x ^= x >> 17
    x ^= (x << 5) & MASK32
    rng[0] = x
    return x


# The kernels index flat one-dimensional arrays (``cnt[t * states + v]``, ``paths[i * width + t]``),
# so that the plain-Python run can take lists, which Python indexes several times faster.
def _cost(i, v, u, t_from, horizon, states, cnt, ids, gptr, gagents, plen):
    """Collisions of robot i stepping from state v to u at timestep t_from."""
    t_to = t_from + 1
    c = 0
    if t_to <= horizon:
        c += cnt[t_to * states + u]
        # A swap: the one path at v at t_to is the one path at u at t_from.
        if cnt[t_to * states + v] == 1 and cnt[t_from * states + u] == 1 \
                and ids[t_to * states + v] == ids[t_from * states + u]:
            c += 1
    for k in range(gptr[u], gptr[u + 1]):
        other = gagents[k]
        if other != i and plen[other] >= 0 and t_to > plen[other]:
            c += 1
    return c


def _enroll(i, paths, row, plen_i, horizon, states, cnt, ids, gptr, gagents, plen, total):
    """Add robot i's path (``plen_i`` steps from ``paths[row]``) to the table; the total collision
    count after it."""
    for t in range(plen_i + 1):
        v = paths[row + t]
        if t > 0:
            total += _cost(i, paths[row + t - 1], v, t - 1, horizon, states, cnt, ids, gptr, gagents, plen)
        cnt[t * states + v] += 1
        ids[t * states + v] += i + 1
    last = paths[row + plen_i]
    for t in range(plen_i + 1, horizon + 1):
        total += cnt[t * states + last]
    plen[i] = plen_i
    return total


def _clear(i, paths, row, horizon, states, cnt, ids, gptr, gagents, plen, total):
    """Remove robot i's path from the table; the total collision count after it."""
    plen_i = plen[i]
    if plen_i < 0:
        return total
    plen[i] = -1
    for t in range(plen_i + 1):
        v = paths[row + t]
        cnt[t * states + v] -= 1
        ids[t * states + v] -= i + 1
        if t > 0:
            total -= _cost(i, paths[row + t - 1], v, t - 1, horizon, states, cnt, ids, gptr, gagents, plen)
    last = paths[row + plen_i]
    for t in range(plen_i + 1, horizon + 1):
        total -= cnt[t * states + last]
    return total


# A binary heap of (key, value) pairs in two arrays, smallest pair first: values (entry numbers) are
# unique, so the order is total and any heap (`plain_kernel`'s heapq) pops the same sequence.
def _before(hkey, hval, a, b):
    return hkey[a] < hkey[b] or (hkey[a] == hkey[b] and hval[a] < hval[b])


def _heap_push(hkey, hval, size, key, val):
    k = size
    hkey[k] = key
    hval[k] = val
    while k > 0:
        p = (k - 1) // 2
        if not _before(hkey, hval, k, p):
            break
        tk = hkey[p]
        hkey[p] = hkey[k]
        hkey[k] = tk
        tv = hval[p]
        hval[p] = hval[k]
        hval[k] = tv
        k = p
    return size + 1


def _heap_pop(hkey, hval, size):
    """Removes the smallest key; returns its value (the new size is ``size - 1``)."""
    top = hval[0]
    size -= 1
    hkey[0] = hkey[size]
    hval[0] = hval[size]
    k = 0
    while True:
        left = 2 * k + 1
        if left >= size:
            break
        m = left
        if left + 1 < size and _before(hkey, hval, left + 1, left):
            m = left + 1
        if not _before(hkey, hval, m, k):
            break
        tk = hkey[m]
        hkey[m] = hkey[k]
        hkey[k] = tk
        tv = hval[m]
        hval[m] = hval[k]
        hval[k] = tv
        k = m
    return top


def _plan_one(i, start, goal, row, dist, nbr, width, deg, horizon, states, margin, cnt, ids, gptr, gagents, plen,
              paths, out, closed, parent, stamp, hkey, hval, e_state, e_g, e_c, e_parent):
    """The fewest-collision path of robot i within its bound into ``paths[out:]``; its length or -1."""
    base = row * states
    d0 = dist[base + start]
    if d0 >= 1 << 30:
        return -1
    bound = d0 + margin
    if bound > horizon:
        bound = horizon
    top = 1 << STATE_BITS
    e_state[0] = start
    e_g[0] = 0
    e_c[0] = 0
    e_parent[0] = -1
    entries = 1
    size = _heap_push(hkey, hval, 0, (d0 << STATE_BITS) + (top - 1 - start), 0)
    found = -1
    while size > 0:
        e = _heap_pop(hkey, hval, size)
        size -= 1
        v = e_state[e]
        if closed[v] == stamp:
            continue
        closed[v] = stamp
        parent[v] = e_parent[e]
        g = e_g[e]
        if v == goal:
            found = g
            break
        for k in range(deg[v]):
            u = nbr[v * width + k]
            du = dist[base + u]
            if u == start or closed[u] == stamp or du + g + 1 > bound:
                continue
            c = e_c[e] + _cost(i, v, u, g, horizon, states, cnt, ids, gptr, gagents, plen)
            e_state[entries] = u
            e_g[entries] = g + 1
            e_c[entries] = c
            e_parent[entries] = v
            size = _heap_push(hkey, hval, size, (c << (F_BITS + STATE_BITS)) + ((g + 1 + du) << STATE_BITS)
                              + (top - 1 - u), entries)
            entries += 1
    if found < 0:
        return -1
    v = goal
    for t in range(found, -1, -1):
        paths[out + t] = v
        v = parent[v]
    return found


def construct(starts, goals, rows, dist, nbr, width, deg, gptr, gagents, horizon, states, margin, max_passes, seed,
              paths, plen, cnt, ids, closed, parent, hkey, hval, e_state, e_g, e_c, e_parent, order, rng):
    """Guide paths for every robot into ``paths`` (row i at ``i * (horizon + 1)``) and ``plen`` (see
    the module docstring); the final total collision count."""
    n = len(starts)
    stride = horizon + 1
    spare = n * stride
    rng[0] = seed
    for i in range(n):
        plen[i] = -1
    total = 0
    last = 0
    passes = 0
    stamp = 0
    while passes < max_passes and (passes < 2 or total < last):
        passes += 1
        last = total
        for k in range(n):
            order[k] = k
        for k in range(n - 1, 0, -1):
            m = _random(rng) % (k + 1)
            t = order[k]
            order[k] = order[m]
            order[m] = t
        for k in range(n):
            i = order[k]
            had = plen[i]
            total = _clear(i, paths, i * stride, horizon, states, cnt, ids, gptr, gagents, plen, total)
            stamp += 1
            # Planned into a spare row first: a robot without a new path keeps its old one.
            length = _plan_one(i, starts[i], goals[i], rows[i], dist, nbr, width, deg, horizon, states, margin, cnt,
                               ids, gptr, gagents, plen, paths, spare, closed, parent, stamp, hkey, hval, e_state,
                               e_g, e_c, e_parent)
            if length >= 0:
                for t in range(length + 1):
                    paths[i * stride + t] = paths[spare + t]
                total = _enroll(i, paths, i * stride, length, horizon, states, cnt, ids, gptr, gagents, plen, total)
            elif had >= 0:
                total = _enroll(i, paths, i * stride, had, horizon, states, cnt, ids, gptr, gagents, plen, total)
        if total == 0:
            break
    return total


# What `jit.compiled` compiles.
FUNCTIONS = ("_random", "_cost", "_enroll", "_clear", "_before", "_heap_push", "_heap_pop", "_plan_one", "construct")


def _heapq_push(hkey, hval, size, key, val):
    if size == 0:
        hkey.clear()
    heapq.heappush(hkey, (key, val))
    return size + 1


def _heapq_pop(hkey, hval, size):
    return heapq.heappop(hkey)[1]


def plain_kernel() -> SimpleNamespace:
    """The functions in plain Python on lists, the heap by `heapq` (C; the same pops in the same
    order, see `_before`): several times faster than this module's own heap in Python."""
    space = dict(vars(sys.modules[__name__]))
    space["_heap_push"], space["_heap_pop"] = _heapq_push, _heapq_pop
    names = {}
    for name in FUNCTIONS:
        plain = space[name]
        names[name] = space[name] = types.FunctionType(plain.__code__, space, name, plain.__defaults__)
    return SimpleNamespace(plain=True, **names)


def build_guide(kernel, starts, goals, rows, dist, nbr, deg, seed: int, margin: int = MARGIN,
                max_passes: int = MAX_PASSES) -> tuple[np.ndarray, np.ndarray] | None:
    """(paths, lengths): guide paths (states, one row per robot, ``lengths[i]`` steps, -1 for none)
    from ``starts`` to ``goals`` (states) along distance rows ``rows``, computed by ``kernel`` (this
    module, `plain_kernel` (on lists) or the compiled copy (on arrays)); None when the map or the paths are too
    large for the A* keys."""
    n = len(starts)
    states = nbr.shape[0]
    if n == 0 or states >= 1 << STATE_BITS:
        return None
    reach = dist[rows, starts]
    reach = reach[reach < 1 << 30]
    horizon = int(reach.max(initial=0)) + margin
    if horizon >= 1 << (F_BITS - 1):
        return None
    owners = np.argsort(goals, kind="stable").astype(np.int32)
    gptr = np.zeros(states + 1, dtype=np.int32)
    np.add.at(gptr, goals + 1, 1)
    gptr = np.cumsum(gptr).astype(np.int32)
    stride = horizon + 1
    cap = int(deg.sum()) + 2
    arrays = dict(
        starts=starts.astype(np.int32), goals=goals.astype(np.int32), rows=rows.astype(np.int32),
        dist=dist.ravel(), nbr=nbr.ravel(), deg=deg, gptr=gptr, gagents=owners,
        paths=np.zeros((n + 1) * stride, dtype=np.int32), plen=np.full(n, -1, dtype=np.int32),
        cnt=np.zeros((horizon + 2) * states, dtype=np.int32), ids=np.zeros((horizon + 2) * states, dtype=np.int32),
        closed=np.zeros(states, dtype=np.int64), parent=np.full(states, -1, dtype=np.int32),
        hkey=np.zeros(cap, dtype=np.int64), hval=np.zeros(cap, dtype=np.int32),
        e_state=np.zeros(cap, dtype=np.int32), e_g=np.zeros(cap, dtype=np.int32), e_c=np.zeros(cap, dtype=np.int32),
        e_parent=np.zeros(cap, dtype=np.int32), order=np.zeros(n, dtype=np.int32), rng=np.zeros(1, dtype=np.int64))
    if kernel is sys.modules[__name__]:
        kernel = plain_kernel()   # numpy scalars would overflow where Python ints and numba's int64 do not
    if getattr(kernel, "plain", False):
        arrays = {name: array.tolist() for name, array in arrays.items()}
        arrays["hkey"] = []
    a = arrays
    kernel.construct(a["starts"], a["goals"], a["rows"], a["dist"], a["nbr"], nbr.shape[1], a["deg"], a["gptr"],
                     a["gagents"], horizon, states, margin, max_passes, (int(seed) & MASK32) or 1, a["paths"],
                     a["plen"], a["cnt"], a["ids"], a["closed"], a["parent"], a["hkey"], a["hval"], a["e_state"],
                     a["e_g"], a["e_c"], a["e_parent"], a["order"], a["rng"])
    paths = np.asarray(a["paths"], dtype=np.int32)[:n * stride].reshape(n, stride)
    return paths, np.asarray(a["plen"], dtype=np.int32)
