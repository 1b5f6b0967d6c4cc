"""Numba kernels of the (k, l) pebble game and its rigid-cluster decomposition.

Private: :mod:`mesoloop.rigidity` validates the input and calls these with contiguous
int32 / int64 arrays. The game is played on a multigraph: vertex ``v`` holds ``k`` pebbles,
``out[v, s]`` is the edge covered by pebble ``s`` of ``v`` (the edge is then directed away
from ``v``) or -1 for a free pebble. Edges are stored by index, so parallel edges (the two
constraints of a non-sliding frictional contact) are told apart.

References: D. J. Jacobs and M. F. Thorpe, Phys. Rev. Lett. 75, 4051 (1995);
D. J. Jacobs and B. Hendrickson, J. Comput. Phys. 137, 346 (1997); A. Lee and I. Streinu,
Discrete Math. 308, 1425 (2008) for the general (k, l) game.
"""

import numpy as np
from numba import njit

_RIGID = 1
_FLOPPY = 2


_FREE = -1
_NO_SLOT = -2  # a joint of the mixed game has fewer pebbles than a body


@njit(cache=True)
def _free_slot(out, v, k):
    for s in range(k):
        if out[v, s] == _FREE:
            return s
    return -1


@njit(cache=True)
def _cover(out, u, v, e, k):
    """Edge ``e`` takes a free pebble of ``u`` (of ``v`` where ``u`` has none left), so it
    points away from that vertex; the gathering before ensures one of them has one."""
    s = _free_slot(out, u, k)
    if s < 0:
        out[v, _free_slot(out, v, k)] = e
    else:
        out[u, s] = e


@njit(cache=True)
def _n_free(out, v, k):
    c = 0
    for s in range(k):
        if out[v, s] == _FREE:
            c += 1
    return c


@njit(cache=True)
def _has_cover(out, v, k):
    for s in range(k):
        if out[v, s] >= 0:
            return True
    return False


@njit(cache=True)
def _next_out_edge(stack, ptr, top, out, k):
    """One step of a depth-first search over covered edges: ``(top, v, slot, e)``.

    ``e`` is the next edge that the vertex on top of the stack covers (its pebble
    ``slot``), or -1 where that slot is free or the vertex is exhausted (then popped).
    """
    v = stack[top]
    if ptr[top] >= k:
        return top - 1, v, -1, -1
    slot = ptr[top]
    ptr[top] += 1
    return top, v, slot, out[v, slot]


@njit(cache=True)
def _bring(src, other, out, k, eu, ev, parent, seen, gen, pv, ps, stack, ptr, visited,
           nvis):
    """Move one free pebble to ``src`` along a directed path, never taking ``other``'s.

    Depth-first search along covered edges from ``src``. On success the edges of the path
    are reversed (each pebble moves one step back) and True is returned. The vertices seen
    are appended to ``visited`` from ``nvis[0]`` on (so that a failed gathering knows the
    reach of the pair). Vertices are the roots of ``parent`` (contracted rigid bodies).
    """
    gen[0] += 1
    g = gen[0]
    seen[src] = g
    seen[other] = g
    visited[nvis[0]] = src
    nvis[0] += 1
    top = 0
    stack[0] = src
    ptr[0] = 0
    while top >= 0:
        top, v, slot, e = _next_out_edge(stack, ptr, top, out, k)
        if e < 0:
            continue
        w = _find_root(parent, eu[e]) + _find_root(parent, ev[e]) - v
        if seen[w] == g:
            continue
        seen[w] = g
        visited[nvis[0]] = w
        nvis[0] += 1
        pv[w] = v
        ps[w] = slot
        fs = _free_slot(out, w, k)
        if fs >= 0:
            x = w
            while x != src:
                y = pv[x]
                sl = ps[x]
                out[x, fs] = out[y, sl]
                out[y, sl] = -1
                fs = sl
                x = y
            return True
        top += 1
        stack[top] = w
        ptr[top] = 0
    return False


@njit(cache=True)
def _gather(u, v, want, out, k, eu, ev, parent, seen, gen, pv, ps, stack, ptr, visited,
            nvis):
    """Bring free pebbles to ``u`` and ``v`` until they hold ``want``; the number held."""
    nvis[0] = 0
    have = _n_free(out, u, k) + _n_free(out, v, k)
    while have < want:
        nvis[0] = 0
        if _has_cover(out, u, k) and _bring(u, v, out, k, eu, ev, parent, seen, gen,
                                              pv, ps, stack, ptr, visited, nvis):
            have += 1
            continue
        if _has_cover(out, v, k) and _bring(v, u, out, k, eu, ev, parent, seen, gen,
                                              pv, ps, stack, ptr, visited, nvis):
            have += 1
            continue
        break
    return have


@njit(cache=True)
def _find_root(parent, a):
    r = a
    while parent[r] != r:
        r = parent[r]
    while parent[a] != r:  # path compression
        nxt = parent[a]
        parent[a] = r
        a = nxt
    return r


@njit(cache=True)
def _search_arrays(n):
    """The work arrays of the pebble searches on ``n`` vertices, zeroed.

    ``seen`` (generation stamps), ``gen`` (the current one), ``pv``/``ps`` (predecessor and
    slot on the path), ``stack``/``ptr`` (the depth-first stack), ``visited``/``nvis`` (the
    vertices a search saw).
    """
    return (np.zeros(n, dtype=np.int64), np.zeros(1, dtype=np.int64),
            np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64),
            np.zeros(n + 1, dtype=np.int64), np.zeros(n + 1, dtype=np.int64),
            np.zeros(2 * n + 2, dtype=np.int64), np.zeros(1, dtype=np.int64))


@njit(cache=True)
def pebble_game(n, k, l, eu, ev, play):
    """Play the (k, l) pebble game on the edges in order.

    Parameters
    ----------
    n, k, l : int
        Vertices, pebbles per vertex, and the count ``|E'| <= k |V'| - l`` of the game.
    eu, ev : int64 arrays, shape (E,)
        Edge endpoints (vertex indices; parallel edges allowed, loops not).
    play : bool array, shape (E,)
        Edges to play (the others are left out, as if absent).

    Returns
    -------
    out : int64 array, shape (n, k)
        The final pebble cover of the contracted graph (rows of roots only).
    independent : bool array, shape (E,)
        Edges accepted by the game (independent constraints).
    root : int64 array, shape (n,)
        The rigid body each vertex was contracted into (itself if none; ``l > k`` never
        contracts).

    Notes
    -----
    A failed gathering of ``l + 1`` pebbles on an edge's endpoints proves that their reach
    spans a tight (rigid) subgraph (Lee and Streinu 2008, lemma 10), so later edges inside
    it are rejected without a search. For ``l = k`` such a set is contracted into one vertex
    (a rigid body has k degrees of freedom, as a vertex has): the count of the rest is
    unchanged, and a search reaching it sees at most k out-edges instead of the whole set,
    which keeps the game near linear where a large rigid cluster grows. For ``l > k`` (the
    bar-joint (2, 3) game, where rigid clusters meet at hinges and cannot be contracted
    into a vertex) each vertex keeps the label of the last tight set found around it, which
    is never wrong, only less often of use.
    """
    m = len(eu)
    out = -np.ones((n, k), dtype=np.int64)
    independent = np.zeros(m, dtype=np.bool_)
    seen, gen, pv, ps, stack, ptr, visited, nvis = _search_arrays(n)
    merge = l <= k
    parent = np.arange(n)
    block = -np.ones(n, dtype=np.int64)
    nblock = 0
    for e in range(m):
        if not play[e]:
            continue
        u = _find_root(parent, eu[e])
        v = _find_root(parent, ev[e])
        if u == v:
            continue  # inside a rigid body: redundant
        if not merge and block[u] >= 0 and block[u] == block[v]:
            continue
        have = _gather(u, v, l + 1, out, k, eu, ev, parent, seen, gen, pv, ps, stack, ptr,
                       visited, nvis)
        if have >= l + 1:
            _cover(out, u, v, e, k)
            independent[e] = True
            continue
        # Rejected: the reach of {u, v} (both failed searches; a vertex that covers no
        # edge reaches only itself) is tight.
        if merge:
            # Contract it to one vertex (a rigid body). No covered edge leaves a reach, so
            # the body keeps no out-edge, and it holds the l = k free pebbles of the reach.
            for t in range(nvis[0]):
                parent[visited[t]] = u
            parent[v] = u
            for s in range(k):
                out[u, s] = -1
        else:
            for t in range(nvis[0]):
                block[visited[t]] = nblock
            block[u] = nblock
            block[v] = nblock
            nblock += 1
    for a in range(n):
        parent[a] = _find_root(parent, a)
    return out, independent, parent


@njit(cache=True)
def _probe(w, cur, out, k, eu, ev, mstamp, mval, seen, gen, stack, ptr, visited, nvis):
    """Can vertex ``w`` get a free pebble while the cluster's pinned pebbles stay put?

    Vertices marked in this cluster search (``mstamp == cur``) short-cut the search: a
    floppy one leads to a pebble, a rigid one to none. On failure the vertices seen are
    left in ``visited[:nvis[0]]``; on success the path (the stack) is marked floppy.
    """
    gen[0] += 1
    g = gen[0]
    seen[w] = g
    nvis[0] = 0
    visited[0] = w
    nvis[0] = 1
    if _free_slot(out, w, k) >= 0:
        mstamp[w] = cur
        mval[w] = _FLOPPY
        return True
    top = 0
    stack[0] = w
    ptr[0] = 0
    while top >= 0:
        top, v, slot, e = _next_out_edge(stack, ptr, top, out, k)
        if e < 0:
            continue
        x = eu[e] + ev[e] - v
        if seen[x] == g:
            continue
        seen[x] = g
        found = False
        if mstamp[x] == cur:
            if mval[x] == _FLOPPY:
                found = True
            else:
                continue  # rigid: nothing beyond it has a free pebble
        elif _free_slot(out, x, k) >= 0:
            found = True
        if found:
            for t in range(top + 1):
                mstamp[stack[t]] = cur
                mval[stack[t]] = _FLOPPY
            mstamp[x] = cur
            mval[x] = _FLOPPY
            return True
        visited[nvis[0]] = x
        nvis[0] += 1
        top += 1
        stack[top] = x
        ptr[top] = 0
    return False


@njit(cache=True)
def _grow_cluster(u, v, cid, out, k, eu, ev, adj_start, adj_edge, mstamp, mval, queue,
                  seen, gen, stack, ptr, visited, nvis):
    """The rigid cluster ``cid`` around the pinned edge (u, v), breadth first.

    A neighbour that cannot get a free pebble is rigid with the cluster, and so is every
    vertex its failed search saw. Marks them ``mstamp == cid``, ``mval == _RIGID``, lists
    them in ``queue`` (u and v first) and returns how many.
    """
    mstamp[u] = cid
    mval[u] = _RIGID
    mstamp[v] = cid
    mval[v] = _RIGID
    queue[0] = u
    queue[1] = v
    nq = 2
    q = 0
    while q < nq:
        a = queue[q]
        q += 1
        for t in range(adj_start[a], adj_start[a + 1]):
            f = adj_edge[t]
            w = eu[f] + ev[f] - a
            if w == a or mstamp[w] == cid:
                continue
            if not _probe(w, cid, out, k, eu, ev, mstamp, mval, seen, gen, stack, ptr,
                          visited, nvis):
                for s in range(nvis[0]):
                    x = visited[s]
                    mstamp[x] = cid
                    mval[x] = _RIGID
                    queue[nq] = x
                    nq += 1
    return nq


@njit(cache=True)
def rigid_clusters(n, k, l, eu, ev, out, adj_start, adj_edge, disjoint):
    """Decompose the edges into rigid clusters (Jacobs and Hendrickson 1997).

    For each edge not yet labelled, ``l + 1`` pebbles are sought on its endpoints: if they
    come, the edge is in no rigid cluster. Otherwise ``l`` pebbles are pinned there and the
    cluster grows from the pair: a neighbour that cannot get a free pebble is rigidly
    attached, and so is every vertex its failed search saw.

    Parameters
    ----------
    n, k, l, eu, ev : as for :func:`pebble_game`, the endpoints mapped to their roots
        (an edge inside a contracted body joins a root to itself and is skipped)
    out : int64 array, shape (n, k)
        The cover that :func:`pebble_game` returned (modified in place: pebbles move).
    adj_start, adj_edge : int64 arrays
        Incident edges of vertex ``v``: ``adj_edge[adj_start[v]:adj_start[v + 1]]``.
    disjoint : bool
        Rigid clusters share no vertex (``l <= k``, or a game whose shared vertex is a
        body): an edge with an end in a cluster found is in no other.

    Returns
    -------
    label : int64 array, shape (E,)
        Rigid cluster of each edge (0, 1, ... in order of discovery), -1 for none.
    vlabel : int64 array, shape (n,)
        The cluster of each vertex (the last found where clusters share vertices), -1.
    member_vertex, member_cluster : int64 arrays
        Every (vertex, cluster) pair of the clusters found.
    n_clusters : int
    """
    m = len(eu)
    label = -np.ones(m, dtype=np.int64)
    vlabel = -np.ones(n, dtype=np.int64)
    mstamp = -np.ones(n, dtype=np.int64)
    mval = np.zeros(n, dtype=np.int8)
    seen, gen, pv, ps, stack, ptr, visited, nvis = _search_arrays(n)
    queue = np.zeros(n, dtype=np.int64)
    ident = np.arange(n)
    mv = np.zeros(n + m + 1, dtype=np.int64)
    mc = np.zeros(n + m + 1, dtype=np.int64)
    nmem = 0
    cid = 0
    for e in range(m):
        if label[e] >= 0:
            continue
        u = eu[e]
        v = ev[e]
        if u == v:
            continue  # inside a contracted body
        if disjoint and (vlabel[u] >= 0 or vlabel[v] >= 0):
            continue
        have = _gather(u, v, l + 1, out, k, eu, ev, ident, seen, gen, pv, ps, stack, ptr,
                       visited, nvis)
        if have > l:
            continue
        nq = _grow_cluster(u, v, cid, out, k, eu, ev, adj_start, adj_edge, mstamp, mval,
                           queue, seen, gen, stack, ptr, visited, nvis)
        if nmem + nq > len(mv):
            mv = _grown(mv, 2 * (nmem + nq))
            mc = _grown(mc, 2 * (nmem + nq))
        for s in range(nq):
            a = queue[s]
            vlabel[a] = cid
            mv[nmem] = a
            mc[nmem] = cid
            nmem += 1
            for t in range(adj_start[a], adj_start[a + 1]):
                f = adj_edge[t]
                w = eu[f] + ev[f] - a
                if mstamp[w] == cid and mval[w] == _RIGID:
                    label[f] = cid
        cid += 1
    return label, vlabel, mv[:nmem].copy(), mc[:nmem].copy(), cid


@njit(cache=True)
def windings(n, cont_start, cont_order, contacts, branch, cell, shift):
    """Per cluster, whether its contacts close a loop around the periodic cell.

    A union-find with offsets places each cluster's particles at unwrapped positions along
    its branch vectors; a contact whose ends are already placed but whose branch disagrees
    with the placement by a lattice vector ``a (Lx, 0) + b (shift, Ly)`` winds the cell
    (``a != 0``: in x, ``b != 0``: in y).

    Returns
    -------
    wraps : bool array, shape (C, 2)
    """
    nc = len(cont_start) - 1
    wraps = np.zeros((nc, 2), dtype=np.bool_)
    parent = np.arange(n)
    off = np.zeros((n, 2))
    size = np.ones(n, dtype=np.int64)
    lx = cell[0]
    ly = cell[1]
    for c in range(nc):
        for t in range(cont_start[c], cont_start[c + 1]):
            ci = cont_order[t]
            for end in range(2):
                p = contacts[ci, end]
                parent[p] = p
                size[p] = 1
                off[p, 0] = 0.0
                off[p, 1] = 0.0
        for t in range(cont_start[c], cont_start[c + 1]):
            ci = cont_order[t]
            i = contacts[ci, 0]
            j = contacts[ci, 1]
            # roots and offsets (position of the vertex relative to its root)
            ri = i
            oxi = 0.0
            oyi = 0.0
            while parent[ri] != ri:
                oxi += off[ri, 0]
                oyi += off[ri, 1]
                ri = parent[ri]
            rj = j
            oxj = 0.0
            oyj = 0.0
            while parent[rj] != rj:
                oxj += off[rj, 0]
                oyj += off[rj, 1]
                rj = parent[rj]
            bx = branch[ci, 0]
            by = branch[ci, 1]
            if ri == rj:
                dx = oxi + bx - oxj
                dy = oyi + by - oyj
                b = np.rint(dy / ly)  # np.round's rounding, cheaper to compile
                a = np.rint((dx - b * shift) / lx)
                if b != 0:
                    wraps[c, 1] = True
                if a != 0:
                    wraps[c, 0] = True
            elif size[ri] >= size[rj]:
                # place root rj so that j sits at i + branch (union by size keeps the
                # chains short, since offsets forbid path compression here)
                parent[rj] = ri
                off[rj, 0] = oxi + bx - oxj
                off[rj, 1] = oyi + by - oyj
                size[ri] += size[rj]
            else:
                parent[ri] = rj
                off[ri, 0] = oxj - bx - oxi
                off[ri, 1] = oyj - by - oyi
                size[rj] += size[ri]
    return wraps


@njit(cache=True)
def _grown(a, size):
    b = np.empty(size, dtype=a.dtype)
    # a loop, not b[:len(a)] = a: numba compiles a slice assignment's broadcast checks
    # and their messages for seconds on the first call after an install
    for i in range(len(a)):
        b[i] = a[i]
    return b


@njit(cache=True)
def _mark_reach(u, v, visited, nvis, in_r, mem, stamp):
    """The reach R of a rejected edge: {u, v} and the vertices its searches saw.

    Marks them ``in_r == stamp`` and lists each once in ``mem``; returns how many.
    """
    nm = 0
    for t in range(-2, nvis[0]):
        x = u if t == -2 else (v if t == -1 else visited[t])
        if in_r[x] != stamp:
            in_r[x] = stamp
            mem[nm] = x
            nm += 1
    return nm


@njit(cache=True)
def _mark_inner(n, nm, mem, stamp, in_r, inner, parent, adj_start, adj_other, ev,
                pin_head, pin_next):
    """Mark ``inner == stamp`` the members of R that go into the new body.

    Bodies of R do, and its joints whose every neighbour (over all edges, and through
    their pins) lies in R.
    """
    for t in range(nm):
        x = mem[t]
        if x >= n:
            inner[x] = stamp
            continue
        ok = True
        for a in range(adj_start[x], adj_start[x + 1]):
            if in_r[_find_root(parent, adj_other[a])] != stamp:
                ok = False
                break
        p = pin_head[x] if ok else -1
        while p >= 0:
            if in_r[_find_root(parent, ev[p])] != stamp:
                ok = False
                break
            p = pin_next[p]
        if ok:
            inner[x] = stamp


@njit(cache=True)
def pebble_game_bodies(n, k, l, eu0, ev0, adj_start, adj_other):
    """Independent edges of the (k, l) game for ``l > k``, rigid sets made rigid bodies.

    A vertex (a joint) holds k pebbles. When an edge is rejected, the reach R of its ends
    is tight; R is replaced by a new body holding l pebbles, into which go the bodies of R
    and its joints whose every neighbour (in the whole edge list, later edges included,
    and through earlier pins) lies in R. Each other joint of R stays a joint, pinned to the
    body by k new edges that it covers. The rigid motions allowed are unchanged, but a
    search that reaches the body sees its at most l out-edges instead of all of R, so a
    large rigid cluster no longer costs a walk through itself for every redundant edge.
    Joints keep their own identity (bars meeting at one joint stay at one point), which a
    plain contraction into one vertex would lose.

    Parameters
    ----------
    n, k, l : int
        Joints, pebbles per joint, and the game's l (pebbles per body).
    eu0, ev0 : int64 arrays, shape (E,)
        Edge endpoints (joint indices).
    adj_start, adj_other : int64 arrays
        Neighbours of joint v over all edges: ``adj_other[adj_start[v]:adj_start[v + 1]]``.

    Returns
    -------
    independent : bool array, shape (E,)
    out : int64 array, shape (V, l)
        The final cover of joints (0 .. n-1) and bodies (n .. V-1).
    eu, ev : int64 arrays
        The edges: the E given, then the pins (joint, body).
    root : int64 array, shape (V,)
        The body each joint went into (itself if none); bodies' roots are bodies.
    """
    m = len(eu0)
    cap_v = n + m + 1
    out = np.full((cap_v, l), _FREE, dtype=np.int64)
    for v in range(n):
        for s in range(k, l):
            out[v, s] = _NO_SLOT
    cap_e = m + 4 * n + 16
    eu = np.empty(cap_e, dtype=np.int64)
    ev = np.empty(cap_e, dtype=np.int64)
    for e in range(m):  # loops: see _grown
        eu[e] = eu0[e]
        ev[e] = ev0[e]
    ne = m
    pin_next = -np.ones(cap_e, dtype=np.int64)
    pin_head = -np.ones(n, dtype=np.int64)
    independent = np.zeros(m, dtype=np.bool_)
    parent = np.arange(cap_v)
    seen, gen, pv, ps, stack, ptr, visited, nvis = _search_arrays(cap_v)
    in_r = np.zeros(cap_v, dtype=np.int64)
    inner = np.zeros(cap_v, dtype=np.int64)
    mem = np.zeros(cap_v, dtype=np.int64)
    stamp = 0
    nb = 0
    for e in range(m):
        u = _find_root(parent, eu[e])
        v = _find_root(parent, ev[e])
        if u == v:
            continue
        have = _gather(u, v, l + 1, out, l, eu, ev, parent, seen, gen, pv, ps, stack, ptr,
                       visited, nvis)
        if have >= l + 1:
            _cover(out, u, v, e, l)
            independent[e] = True
            continue
        stamp += 1
        nm = _mark_reach(u, v, visited, nvis, in_r, mem, stamp)
        body = n + nb
        nb += 1
        _mark_inner(n, nm, mem, stamp, in_r, inner, parent, adj_start, adj_other, ev,
                    pin_head, pin_next)
        for s in range(l):
            out[body, s] = _FREE
        for t in range(nm):
            x = mem[t]
            if inner[x] == stamp:
                parent[x] = body
                continue
            if ne + k > len(eu):
                size = 2 * len(eu)
                eu = _grown(eu, size)
                ev = _grown(ev, size)
                pin_next = _grown(pin_next, size)
            for q in range(k):
                eu[ne] = x
                ev[ne] = body
                pin_next[ne] = pin_head[x]
                pin_head[x] = ne
                out[x, q] = ne
                ne += 1
    nv = n + nb
    root = np.empty(nv, dtype=np.int64)
    for a in range(nv):
        root[a] = _find_root(parent, a)
    return independent, out[:nv].copy(), eu[:ne].copy(), ev[:ne].copy(), root
