"""LaCAM with PIBT on flat integer arrays, for the classic motion model (the fast core).

The model: robots on one shared graph, one move per timestep, and radii small enough
(``r_i + r_j < 1/sqrt(2)`` on a 4-connected grid) that two discs can only meet by a *vertex*
conflict (same cell at the same time) or a *swap* (two robots exchanging cells): then the
swept-disc check reduces to two array look-ups, ``occ_next[cell]`` and ``occ_now[cell]``,
which is the only place two robots can meet. `lacam.LaCAMPlanner` uses this core when the
agents fit the model (`flat.fits_classic`) and the general `pibt`/`lacam` code otherwise.

Everything lives in preallocated numpy arrays (no per-step Python objects):

- the graph as a neighbour table ``nbr[state, k]`` (``-1`` padded) with ``deg[state]`` and the
  cell each state occupies, ``cell_of[state]``. States are cells today; a motion model with
  headings makes a state a (cell, heading) pair while conflicts stay keyed by cell;
- distance fields ``dist[row, state]`` (int32, one row per distinct target, shared);
- the search nodes: configuration ``cfg[node]`` (state per agent), targets visited
  ``vis[node]``, PIBT priorities ``pri[node]`` and the order they give ``order[node]``, the
  parent, a hash, and the node's queue of low-level constraints (a linked list);
- the low-level constraints ("agent who goes to where", a tree through ``c_parent``);
- an open-addressing hash table of node ids keyed by a rolling hash of the configuration
  (computed over the arrays, never by building tuples; a hit is confirmed element-wise);
- the DFS stack (LaCAM's open list).

The high level is LaCAM's (Okumura, AAAI 2023): the DFS takes the top node, pops its next
constraint (growing the constraint tree by one agent, every move of that agent in a seeded
shuffled order), lets PIBT fill in every unconstrained agent, and pushes the resulting
configuration, or the node that already holds it. A node is dropped once its constraint
queue is empty. PIBT (Okumura et al., AIJ 2022) takes the agents by priority, each trying
its moves nearest to its target first, pushing (with priority inheritance and backtracking)
the agents on the cells it wants. It includes the *swap* technique of Okumura (IJCAI 2023,
"Improving LaCAM for scalable eventually optimal MAPF"): when two robots face each other in
a corridor where one must pass the other, the one pushing steps back and pulls the other
along, instead of both waiting for ever. A robot heading for its first target tries the next
state of its guide path (`scatter`) before the others: robots spread over the room instead of
meeting head-on on their shortest paths.

The functions are plain Python in the subset numba compiles (`jit.compiled`). Random numbers
come from the core's own xorshift generator (seeded from the caller's numpy generator) and all
arithmetic is on integers that fit 64 bits, so the compiled and the plain runs give identical
paths.
`search` works in chunks of ``budget`` high-level iterations and can be called again to
resume; it returns `RUNNING`, `SOLVED`, `EXHAUSTED` or `NEED_SPACE` (the caller grows the
arrays and resumes).
"""

from __future__ import annotations

import numpy as np

RUNNING, SOLVED, EXHAUSTED, NEED_SPACE = 0, 1, 2, 3
# Counters (``ctr``): nodes, constraints, stack size, iterations, random state, solution node,
# fewest agents off their goal in any configuration so far.
C_NODES, C_CONS, C_SP, C_ITER, C_RNG, C_FOUND, C_BEST = 0, 1, 2, 3, 4, 5, 6
MASK32 = 0xFFFFFFFF
HASH_MASK = (1 << 43) - 1


def _random(ctr):
    """The next 32-bit xorshift number (state in ``ctr[C_RNG]``, never 0)."""
    x = ctr[C_RNG]
    x ^= (x << 13) & MASK32
    x ^= x >> 17
    x ^= (x << 5) & MASK32
    ctr[C_RNG] = x
    return x


def _hash(cfg, vis):
    h = np.int64(1469598103)
    for i in range(cfg.shape[0]):
        h = ((h * 1000003) ^ (np.int64(cfg[i]) + (np.int64(vis[i]) << 24))) & HASH_MASK
    return h


def _slot(h, size):
    return (h ^ (h >> 17)) & (size - 1)


def _lookup(table, nhash, cfg_pool, vis_pool, h, cfg, vis):
    """The node holding (cfg, vis), or -1."""
    size = table.shape[0]
    s = _slot(h, size)
    while table[s] != -1:
        node = table[s]
        if nhash[node] == h:
            same = True
            for i in range(cfg.shape[0]):
                if cfg_pool[node, i] != cfg[i] or vis_pool[node, i] != vis[i]:
                    same = False
                    break
            if same:
                return node
        s = (s + 1) & (size - 1)
    return -1


def _insert(table, h, node):
    size = table.shape[0]
    s = _slot(h, size)
    while table[s] != -1:
        s = (s + 1) & (size - 1)
    table[s] = node


def rehash(table, nhash, count):
    """Fill an empty (larger) ``table`` with nodes 0 .. count-1."""
    for node in range(count):
        _insert(table, nhash[node], node)


def _blocked(state, origin, nbr, deg, occ_now, dist, rows, cell_of):
    """Whether neighbour ``state`` of a corridor cell counts as a wall: where we came from, or a
    dead end holding a robot on its target."""
    if state == origin:
        return True
    if deg[state] == 1:
        a = occ_now[cell_of[state]]
        if a != -1 and dist[rows[a], state] == 0:
            return True
    return False


def _swap_required(pusher, puller, v_pusher, v_puller, nbr, deg, occ_now, dist, rows, cell_of):
    """Simulates pushing ``puller`` down a corridor: True when the pusher cannot get past unless
    the two swap (the corridor ends before a cell where one could step aside)."""
    steps = 0
    while dist[rows[pusher], v_puller] < dist[rows[pusher], v_pusher] and steps < deg.shape[0]:
        steps += 1
        free = 0
        other = -1
        for k in range(deg[v_puller]):
            u = nbr[v_puller, k]
            if not _blocked(u, v_pusher, nbr, deg, occ_now, dist, rows, cell_of):
                free += 1
                other = u
        if free >= 2:
            return False   # the puller can step aside
        if free == 0:
            break
        v_pusher = v_puller
        v_puller = other
    return (dist[rows[puller], v_pusher] < dist[rows[puller], v_puller]
            and (dist[rows[pusher], v_pusher] == 0 or dist[rows[pusher], v_puller] < dist[rows[pusher], v_pusher]))


def _swap_possible(v_pusher, v_puller, nbr, deg, occ_now, dist, rows, cell_of):
    """Whether going back along the corridor from ``v_puller`` reaches a cell with room to swap."""
    origin = v_pusher
    steps = 0
    while v_puller != origin and steps < deg.shape[0]:
        steps += 1
        free = 0
        other = -1
        for k in range(deg[v_puller]):
            u = nbr[v_puller, k]
            if not _blocked(u, v_pusher, nbr, deg, occ_now, dist, rows, cell_of):
                free += 1
                other = u
        if free >= 2:
            return True
        if free == 0:
            return False
        v_pusher = v_puller
        v_puller = other
    return False


def _swap_partner(i, cur, nxt, cand, nbr, deg, occ_now, dist, rows, cell_of):
    """The robot agent i should swap with (it then retreats and pulls that robot along), or -1."""
    v = cur[i]
    best = cand[i, 0]
    if best == v:
        return -1
    j = occ_now[cell_of[best]]
    if j != -1 and nxt[j] == -1 and _swap_required(i, j, v, best, nbr, deg, occ_now, dist, rows, cell_of) \
            and _swap_possible(best, v, nbr, deg, occ_now, dist, rows, cell_of):
        return j
    # Clearing: a robot behind i that i's advance would otherwise drag into a dead end.
    for k in range(deg[v]):
        u = nbr[v, k]
        a = occ_now[cell_of[u]]
        if a == -1 or u == best:
            continue
        if _swap_required(a, i, v, best, nbr, deg, occ_now, dist, rows, cell_of) \
                and _swap_possible(best, v, nbr, deg, occ_now, dist, rows, cell_of):
            return a
    return -1


def _pibt(i, cur, nxt, occ_now, occ_next, cand, keys, nbr, deg, dist, rows, cell_of, ctr, trow, gkeys, gvals):
    """Give agent i a next state (PIBT with priority inheritance, backtracking and swap)."""
    v = cur[i]
    n = deg[v] + 1
    for k in range(n - 1):
        cand[i, k] = nbr[v, k]
    cand[i, n - 1] = v
    for k in range(n):
        # Nearest to the target first, ties by a coin; waiting (the last candidate) wins its ties:
        # with headings a robot on its goal would otherwise turn round at random for ever, and on
        # a grid of cells no neighbour is as near as the cell itself (the coin is drawn all the same).
        coin = _random(ctr) / 4294967296.0
        keys[k] = dist[rows[i], cand[i, k]] + (0.0 if k == n - 1 else coin)
    # Insertion sort of at most five candidates, nearest to the target first.
    for k in range(1, n):
        key = keys[k]
        c = cand[i, k]
        m = k - 1
        while m >= 0 and keys[m] > key:
            keys[m + 1] = keys[m]
            cand[i, m + 1] = cand[i, m]
            m -= 1
        keys[m + 1] = key
        cand[i, m + 1] = c
    if rows[i] == trow[i, 0]:
        # The guide path's next state first (`scatter`), the others in distance order.
        g = _guide_next(i, v, nbr.shape[0], gkeys, gvals)
        for k in range(1, n):
            if cand[i, k] == g:
                for m in range(k, 0, -1):
                    cand[i, m] = cand[i, m - 1]
                cand[i, 0] = g
                break
    partner = _swap_partner(i, cur, nxt, cand, nbr, deg, occ_now, dist, rows, cell_of)
    pull = -1   # the partner's move onto i's cell (v itself on cells; with headings, only facing it)
    if partner != -1:
        w = cur[partner]
        for m in range(deg[w]):
            if cell_of[nbr[w, m]] == cell_of[v]:
                pull = nbr[w, m]
        if pull == -1:
            partner = -1
    if partner != -1:
        for k in range(n // 2):
            c = cand[i, k]
            cand[i, k] = cand[i, n - 1 - k]
            cand[i, n - 1 - k] = c
    here = cell_of[v]
    for k in range(n):
        u = cand[i, k]
        cu = cell_of[u]
        if occ_next[cu] != -1:
            continue   # vertex conflict
        ak = occ_now[cu]
        if ak != -1 and nxt[ak] != -1 and cell_of[nxt[ak]] == here:
            continue   # swap conflict
        occ_next[cu] = i
        nxt[i] = u
        if ak != -1 and ak != i and nxt[ak] == -1:
            if not _pibt(ak, cur, nxt, occ_now, occ_next, cand, keys, nbr, deg, dist, rows, cell_of, ctr, trow,
                         gkeys, gvals):
                continue
        if k == 0 and partner != -1 and nxt[partner] == -1 and occ_next[here] == -1:
            nxt[partner] = pull
            occ_next[here] = partner
        return True
    # No move: stay on the cell. With headings, turned towards a neighbouring cell no robot holds
    # now or next, if a turn does that, so that it can make way next step (on cells: v itself).
    stay = v
    for k in range(n):
        u = cand[i, k]
        if u != v and cell_of[u] == here:
            for m in range(deg[u]):
                ahead = cell_of[nbr[u, m]]
                if ahead != here and occ_now[ahead] == -1 and occ_next[ahead] == -1:
                    stay = u
            if stay != v:
                break
    nxt[i] = stay
    occ_next[here] = i
    return False


def _configure(node, con, cur, nxt, occ_now, occ_next, cand, keys, rows, nbr, deg, dist, cell_of,
               cfg_pool, order_pool, c_parent, c_who, c_where, ctr, trow, gkeys, gvals):
    """PIBT's next configuration from ``node`` under constraint ``con`` into ``nxt``; False when
    the constraints cannot be honoured or PIBT finds no move for some agent."""
    n_agents = cur.shape[0]
    for i in range(n_agents):
        cur[i] = cfg_pool[node, i]
        nxt[i] = -1
        occ_now[cell_of[cur[i]]] = i
    ok = True
    c = con
    while c != -1 and c_parent[c] != -1:
        who = c_who[c]
        where = c_where[c]
        cw = cell_of[where]
        if occ_next[cw] != -1:
            ok = False
            break
        j = occ_now[cw]
        if j != -1 and nxt[j] != -1 and cell_of[nxt[j]] == cell_of[cur[who]]:
            ok = False
            break
        nxt[who] = where
        occ_next[cw] = who
        c = c_parent[c]
    if ok:
        for k in range(n_agents):
            i = order_pool[node, k]
            if nxt[i] == -1 and not _pibt(i, cur, nxt, occ_now, occ_next, cand, keys, nbr, deg, dist, rows,
                                          cell_of, ctr, trow, gkeys, gvals):
                ok = False
                break
    for i in range(n_agents):
        occ_now[cell_of[cur[i]]] = -1
        if nxt[i] != -1:
            occ_next[cell_of[nxt[i]]] = -1
    if not ok:
        return False
    # The checks are local: confirm the whole step (a constrained robot can be overruled by a
    # pushed one that found no move and stays).
    for i in range(n_agents):
        cn = cell_of[nxt[i]]
        if occ_next[cn] != -1:
            ok = False
        occ_next[cn] = i
        occ_now[cell_of[cur[i]]] = i
    if ok:
        for i in range(n_agents):
            j = occ_now[cell_of[nxt[i]]]
            if j != -1 and j != i and cell_of[nxt[j]] == cell_of[cur[i]]:
                ok = False
                break
    for i in range(n_agents):
        occ_next[cell_of[nxt[i]]] = -1
        occ_now[cell_of[cur[i]]] = -1
    return ok


def _advance(agent, visited, state, tstate, ntg, cell_of):
    """Targets are cells (``tstate``): reached on that cell with any state of it."""
    while visited < ntg[agent] and tstate[agent, visited] == cell_of[state]:
        visited += 1
    return visited


def _off_goal(cfg, vis, tstate, ntg, has_goals, cell_of):
    """How many agents with goals have not visited them all or stand off their last one."""
    off = 0
    for i in range(cfg.shape[0]):
        if has_goals[i] and (vis[i] < ntg[i] or cell_of[cfg[i]] != tstate[i, ntg[i] - 1]):
            off += 1
    return off


def _set_rows(node, vis_pool, trow, ntg, rows):
    for i in range(rows.shape[0]):
        g = vis_pool[node, i]
        if g > ntg[i] - 1:
            g = ntg[i] - 1
        rows[i] = trow[i, g]


def add_node(cfg, vis, pri, parent, cfg_pool, vis_pool, pri_pool, order_pool, parent_pool, qhead, qtail,
             nhash, table, c_parent, c_who, c_where, c_depth, c_next, stack, tstate, ntg, has_goals, cell_of, ctr):
    """Store a new node (its root constraint queued), push it; returns its id."""
    node = ctr[C_NODES]
    ctr[C_NODES] += 1
    for i in range(cfg.shape[0]):
        cfg_pool[node, i] = cfg[i]
        vis_pool[node, i] = vis[i]
        pri_pool[node, i] = pri[i]
    order = np.argsort(-pri_pool[node], kind="mergesort")
    for k in range(cfg.shape[0]):
        order_pool[node, k] = order[k]
    parent_pool[node] = parent
    h = _hash(cfg, vis)
    nhash[node] = h
    _insert(table, h, node)
    c = ctr[C_CONS]
    ctr[C_CONS] += 1
    c_parent[c] = -1
    c_who[c] = -1
    c_where[c] = -1
    c_depth[c] = 0
    c_next[c] = -1
    qhead[node] = c
    qtail[node] = c
    stack[ctr[C_SP]] = node
    ctr[C_SP] += 1
    off = _off_goal(cfg, vis, tstate, ntg, has_goals, cell_of)
    if off < ctr[C_BEST]:
        ctr[C_BEST] = off
    if off == 0:
        ctr[C_FOUND] = node
    return node


def search(budget, max_nodes, nbr, deg, cell_of, dist, trow, tstate, ntg, has_goals, fraction,
           cfg_pool, vis_pool, pri_pool, order_pool, parent_pool, qhead, qtail, nhash, table,
           c_parent, c_who, c_where, c_depth, c_next, stack,
           cur, nxt, occ_now, occ_next, cand, keys, rows, new_vis, new_pri, moves, ctr, gkeys, gvals):
    """Run up to ``budget`` iterations of LaCAM's DFS (see the module docstring); ``gkeys``/``gvals``
    hold the robots' guide paths (`flat.guide_table`; empty: none)."""
    n_agents = cur.shape[0]
    width = nbr.shape[1] + 1
    done = 0
    while done < budget:
        if ctr[C_FOUND] != -1:
            return SOLVED
        if ctr[C_SP] == 0:
            return EXHAUSTED
        if ctr[C_NODES] >= max_nodes:
            return RUNNING
        # Room for one node, its root constraint, a constraint per move, two stack entries and a
        # hash table at most half full.
        if (ctr[C_NODES] + 1 > cfg_pool.shape[0] or ctr[C_CONS] + width + 1 > c_parent.shape[0]
                or ctr[C_SP] + 2 > stack.shape[0] or 2 * (ctr[C_NODES] + 1) > table.shape[0]):
            return NEED_SPACE
        done += 1
        ctr[C_ITER] += 1
        node = stack[ctr[C_SP] - 1]
        con = qhead[node]
        if con == -1:
            ctr[C_SP] -= 1
            continue
        qhead[node] = c_next[con]
        if qhead[node] == -1:
            qtail[node] = -1
        depth = c_depth[con]
        if depth < n_agents:
            # Grow the constraint tree: the next agent in the node's order, each of its moves.
            agent = order_pool[node, depth]
            v = cfg_pool[node, agent]
            count = deg[v] + 1
            for k in range(count - 1):
                moves[k] = nbr[v, k]
            moves[count - 1] = v
            for k in range(count - 1, 0, -1):
                m = _random(ctr) % (k + 1)
                t = moves[k]
                moves[k] = moves[m]
                moves[m] = t
            for k in range(count):
                c = ctr[C_CONS]
                ctr[C_CONS] += 1
                c_parent[c] = con
                c_who[c] = agent
                c_where[c] = moves[k]
                c_depth[c] = depth + 1
                c_next[c] = -1
                if qtail[node] == -1:
                    qhead[node] = c
                else:
                    c_next[qtail[node]] = c
                qtail[node] = c
        _set_rows(node, vis_pool, trow, ntg, rows)
        if not _configure(node, con, cur, nxt, occ_now, occ_next, cand, keys, rows, nbr, deg, dist, cell_of,
                          cfg_pool, order_pool, c_parent, c_who, c_where, ctr, trow, gkeys, gvals):
            continue
        for i in range(n_agents):
            old = vis_pool[node, i]
            new_vis[i] = _advance(i, old, nxt[i], tstate, ntg, cell_of)
            arrived = new_vis[i] > old or (new_vis[i] == ntg[i] and cell_of[nxt[i]] == tstate[i, ntg[i] - 1])
            new_pri[i] = fraction[i] if arrived else pri_pool[node, i] + 1.0
        h = _hash(nxt, new_vis)
        known = _lookup(table, nhash, cfg_pool, vis_pool, h, nxt, new_vis)
        if known != -1:
            stack[ctr[C_SP]] = known
            ctr[C_SP] += 1
            continue
        add_node(nxt, new_vis, new_pri, node, cfg_pool, vis_pool, pri_pool, order_pool, parent_pool, qhead, qtail,
                 nhash, table, c_parent, c_who, c_where, c_depth, c_next, stack, tstate, ntg, has_goals, cell_of, ctr)
    return RUNNING if ctr[C_FOUND] == -1 else SOLVED


def _guide_next(i, v, states, gkeys, gvals):
    """The next state of agent i's guide path from state v, or -1: a binary search of the key
    ``i * states + v`` in the sorted ``gkeys`` (`flat.guide_table`)."""
    key = np.int64(i) * states + v
    lo = 0
    hi = gkeys.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if gkeys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    if lo < gkeys.shape[0] and gkeys[lo] == key:
        return gvals[lo]
    return -1


# What `jit.compiled` compiles (every function here).
FUNCTIONS = ("_random", "_hash", "_slot", "_lookup", "_insert", "rehash", "_blocked", "_swap_required", "_swap_possible", "_swap_partner", "_pibt", "_configure", "_advance", "_off_goal", "_set_rows", "add_node", "search",
             "_guide_next")
