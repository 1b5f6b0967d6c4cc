"""How contact loops transform between two snapshots: kept, merged, split, born, gone.

::

    tr = track_loops(loops_a, loops_b)          # two consecutive snapshots of a run
    tr.counts                                   # events of each kind
    tr.matrix                                   # (4, 4) pairs L3..L6+ before -> after
    loop_lifetimes([loops_0, loops_1, ...], strains)   # how long loops of each type live

Loops are matched by their particles, through their ids (:attr:`Loops.ids`), which are
stable within a run and within a series of frames: the indices may differ, the ids may not.

How loops are paired
--------------------
The contacts present in both snapshots make a common network C. Each loop of C is a union
of loops of the first snapshot (they merged across the contacts lost) and a union of loops
of the second (they split across the contacts gained). Loops are put together through the
directed branches of C: the loop on the left of branch u -> v before and the one on its
left after are in the same loop of C, and the two loops on either side of a contact lost
(before) or gained (after) are too. The region outside every loop (the outer face, and the
walks that wrap around a periodic cell) is one more "loop", the outside. Each group of
loops so joined is one event:

``kept``
    one loop before, one after, the same particles;
``rearranged``
    one loop before and one after with different particles (a bridge or dangling contact
    inside changed), or two or more before and two or more after;
``merged``
    two or more loops before, one after (contacts lost joined them);
``split``
    one loop before, two or more after (contacts gained divided it);
``born``, ``gone``
    loops after (before) whose group holds no loop before (after), or that join the
    outside: a loop opened to the outside is gone, one closed off from it is born.

The balance of every pair::

    n_before + born - gone - sum(a - 1 over merges) + sum(b - 1 over splits)
             + sum(b - a over rearrangements) = n_after

(a, b: loops before and after in the event) counts each loop in one event; it is checked
on every pair (:attr:`LoopTransitions.balance_holds`; :func:`track_loops` raises when it
fails, which would be a bug).

The transition matrix ``matrix[i, j]`` counts the pairs (a loop of type i before, a loop
of type j after) in the same kept, merged, split or rearranged event, types L3, L4, L5, L6+
by :attr:`Loops.sides` (loops of fewer than 3 sides stay out of the matrix but are
counted in the events and the balance). Divided by the axial-strain step it is a rate per
unit strain (:meth:`LoopTransitions.rates`).

Where the embedding of C differs between the two snapshots (a particle's contacts change
their angular order without any contact lost or gained, which needs large rotations
between snapshots) the groups join more loops than the contacts changed, and the event is
counted as rearranged rather than missed.
"""

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .rundir import LOOP_TYPES, TRANSITION_COLUMNS

__all__ = ["LoopTransitions", "track_loops", "loop_lifetimes", "TRANSITION_COLUMNS",
           "EVENTS"]

#: The kinds of event, in the order of :attr:`LoopTransitions.counts`.
EVENTS = ("kept", "merged", "split", "rearranged", "born", "gone")



@dataclass(frozen=True)
class LoopTransitions:
    """What became of the loops between two snapshots.

    Attributes
    ----------
    status_before : ndarray of str, shape (La,)
        Per loop of the first snapshot: ``kept``, ``merged``, ``split``, ``rearranged`` or
        ``gone``.
    status_after : ndarray of str, shape (Lb,)
        Per loop of the second: ``kept``, ``merged``, ``split``, ``rearranged`` or ``born``.
    event_before, event_after : ndarray of int
        The event (group) of each loop; loops of one event share the number.
    match : ndarray of int, shape (La,)
        For a kept loop, the index of the same loop after; -1 otherwise.
    counts : dict
        Events of each kind of :data:`EVENTS` (``born``, ``gone``: loops).
    matrix : ndarray of int, shape (4, 4)
        Pairs (type before, type after) in kept, merged, split and rearranged events, types
        L3, L4, L5, L6+.
    born_by_type, gone_by_type : ndarray of int, shape (4,)
        Loops born and gone of each type.
    n_before, n_after : int
        Loops of the two snapshots.
    contacts_lost, contacts_gained : int
    balance : dict
        The terms of the balance (module notes) and ``holds``.
    """

    status_before: np.ndarray
    status_after: np.ndarray
    event_before: np.ndarray
    event_after: np.ndarray
    match: np.ndarray
    counts: dict
    matrix: np.ndarray
    born_by_type: np.ndarray
    gone_by_type: np.ndarray
    n_before: int
    n_after: int
    contacts_lost: int
    contacts_gained: int
    balance: dict

    @property
    def balance_holds(self):
        """Whether the balance of the module notes holds."""
        return bool(self.balance["holds"])

    def rates(self, strain_step):
        """The transition matrix per unit strain.

        Parameters
        ----------
        strain_step : float
            The strain between the two snapshots (e.g. the axial-strain step), a fraction.

        Returns
        -------
        ndarray, shape (4, 4)
            ``matrix / |strain_step|``; NaN when the step is 0.
        """
        step = abs(float(strain_step))
        if not step > 0:
            return np.full((4, 4), np.nan)
        return self.matrix / step

    def summary(self, strain_step=np.nan):
        """The transition columns of ``indexes.csv`` (:data:`TRANSITION_COLUMNS`).

        Counts of events (``tr_born``, ``tr_gone``: loops), the fraction of the loops
        before that are kept, and events per unit of ``strain_step`` (NaN where the step is
        0 or unknown).

        Parameters
        ----------
        strain_step : float, optional
            The axial strain between the two snapshots (its sign is ignored).

        Returns
        -------
        dict
            One value per column of :data:`TRANSITION_COLUMNS`: ``tr_kept, tr_merged,
            tr_split, tr_rearranged, tr_born, tr_gone`` (counts),
            ``tr_kept_fraction``, the rates per unit strain and ``tr_balance_holds``.
        """
        step = abs(float(strain_step))
        per = (lambda v: v / step) if step > 0 else (lambda v: np.nan)
        c = self.counts
        return {
            "tr_kept": c["kept"], "tr_merged": c["merged"], "tr_split": c["split"],
            "tr_rearranged": c["rearranged"], "tr_born": c["born"], "tr_gone": c["gone"],
            "tr_kept_fraction": c["kept"] / self.n_before if self.n_before else np.nan,
            "tr_merge_rate": per(c["merged"]), "tr_split_rate": per(c["split"]),
            "tr_rearrange_rate": per(c["rearranged"]), "tr_birth_rate": per(c["born"]),
            "tr_death_rate": per(c["gone"]), "tr_balance_holds": self.balance_holds,
        }


def _half_edges(loops, encode):
    """Directed branches (u -> v, compact particle codes) of every loop, and their loop."""
    m = encode(np.asarray(loops.ids)[np.asarray(loops.members)])
    off = np.asarray(loops.offsets)
    if not len(m):
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
    nxt = np.arange(1, len(m) + 1)
    nxt[off[1:] - 1] = off[:-1]  # the last particle of a loop goes back to its first
    face = np.repeat(np.arange(len(off) - 1), np.diff(off))
    return m, m[nxt], face


def _undirected(u, v, n):
    return np.minimum(u, v) * n + np.maximum(u, v)


def _face_of(keys_sorted, faces_sorted, query, outside):
    """Loop on the left of each directed branch in ``query`` (``outside`` if none)."""
    if not len(keys_sorted):
        return np.full(len(query), outside, dtype=np.int64)
    pos = np.searchsorted(keys_sorted, query)
    pos = np.minimum(pos, len(keys_sorted) - 1)
    hit = keys_sorted[pos] == query
    return np.where(hit, faces_sorted[pos], outside)


def _contact_keys(loops, contacts, encode, n, u, v):
    """Undirected contact keys: of ``contacts`` (particle indices of ``loops``), else of
    the loops' own branches."""
    if contacts is None:
        return np.unique(_undirected(u, v, n))
    c = np.asarray(contacts)
    if c.size == 0:
        return np.zeros(0, np.int64)
    if c.ndim != 2 or c.shape[1] != 2:
        raise InputError(f"contacts must have shape (M, 2), got {c.shape}", "contacts")
    ids = np.asarray(loops.ids)
    if c.min() < 0 or c.max() >= len(ids):
        raise InputError("contacts refer to particles the loops' network does not have",
                         "contacts")
    cu, cv = encode(ids[c[:, 0]]), encode(ids[c[:, 1]])
    return np.unique(_undirected(cu, cv, n))


def track_loops(loops_a, loops_b, contacts_a=None, contacts_b=None, *, check=True):
    """Classify what became of each loop between two snapshots (see the module notes).

    Parameters
    ----------
    loops_a, loops_b : mesoloop.network.Loops
        The loops of two snapshots of one run or series, in order, from
        :func:`mesoloop.network.find_loops`.
    contacts_a, contacts_b : array_like of int, shape (M, 2), optional
        All the contacts of each snapshot as particle indices of its network (its
        ``contacts``). Without them the contacts are those on the loops' boundaries, which
        is enough unless a contact that stays is on no loop after.
    check : bool
        Raise when the balance fails (a bug: every loop must be in one event).

    Returns
    -------
    LoopTransitions
    """
    ids_a, ids_b = np.asarray(loops_a.ids), np.asarray(loops_b.ids)
    every = np.union1d(ids_a, ids_b)  # the particle ids of both, sorted: their codes
    n = max(len(every), 1)

    def encode(ids):
        return np.searchsorted(every, np.asarray(ids, dtype=every.dtype))
    ua, va, fa = _half_edges(loops_a, encode)
    ub, vb, fb = _half_edges(loops_b, encode)
    la, lb = len(loops_a), len(loops_b)
    out_a, out_b = la, lb

    ka = ua * n + va
    kb = ub * n + vb
    oa, ob = np.argsort(ka), np.argsort(kb)
    ka_s, fa_s = ka[oa], fa[oa]
    kb_s, fb_s = kb[ob], fb[ob]

    ca = _contact_keys(loops_a, contacts_a, encode, n, ua, va)
    cb = _contact_keys(loops_b, contacts_b, encode, n, ub, vb)
    lost = np.setdiff1d(ca, cb, assume_unique=True)
    gained = np.setdiff1d(cb, ca, assume_unique=True)
    common = np.intersect1d(ca, cb, assume_unique=True)

    def sides(keys_sorted, faces_sorted, keys, outside):
        """The loops on either side of each contact, and whether it is dangling.

        A branch on no loop walk has the outside on that side when its reverse is on a
        loop; when neither direction is, the contact dangles (into a loop or the outside:
        the walks do not say which) and has the same region on both sides.
        """
        lo, hi = keys // n, keys % n
        s1 = _face_of(keys_sorted, faces_sorted, lo * n + hi, -1)
        s2 = _face_of(keys_sorted, faces_sorted, hi * n + lo, -1)
        dangling = (s1 < 0) & (s2 < 0)
        return np.where(s1 < 0, outside, s1), np.where(s2 < 0, outside, s2), dangling

    # nodes: loops before 0..la-1, outside la; loops after la+1 .. la+lb, outside la+lb+1
    shift = la + 1
    edges = [np.array([[out_a, shift + out_b]])]
    x1, x2, dx = sides(ka_s, fa_s, lost, out_a)
    edges.append(np.column_stack([x1, x2])[~dx])  # a contact lost joins its two loops
    y1, y2, dy = sides(kb_s, fb_s, gained, out_b)
    edges.append(shift + np.column_stack([y1, y2])[~dy])  # a contact gained divided one
    x1, x2, dx = sides(ka_s, fa_s, common, out_a)
    y1, y2, dy = sides(kb_s, fb_s, common, out_b)
    both = ~dx & ~dy
    # a branch of the common network has one loop of it on its left: the loop before and
    # the loop after there are parts of it
    edges.append(np.column_stack([x1, shift + y1])[both])
    edges.append(np.column_stack([x2, shift + y2])[both])
    # a contact that dangles on one side dangles in the common network: its two sides on
    # the other side are parts of one loop of it
    edges.append(shift + np.column_stack([y1, y2])[dx & ~dy])
    edges.append(np.column_stack([x1, x2])[dy & ~dx])
    e = np.vstack(edges)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nodes = la + lb + 2
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(nodes, nodes))
    _, label = connected_components(g, directed=False)
    ev_a, ev_b = label[:la], label[shift:shift + lb]
    outside = label[out_a]
    n_events = label.max() + 1
    a_count = np.bincount(ev_a, minlength=n_events)
    b_count = np.bincount(ev_b, minlength=n_events)

    kind = np.full(n_events, "", dtype=object)
    kind[(a_count == 1) & (b_count == 1)] = "one"
    kind[(a_count >= 2) & (b_count == 1)] = "merged"
    kind[(a_count == 1) & (b_count >= 2)] = "split"
    kind[(a_count >= 2) & (b_count >= 2)] = "rearranged"
    kind[(a_count == 0) | (b_count == 0)] = "open"
    kind[outside] = "open"

    # one loop before and one after: kept when they hold the same particles
    match = np.full(la, -1, dtype=np.int64)
    first_b = np.full(n_events, -1, dtype=np.int64)
    first_b[ev_b[::-1]] = np.arange(lb)[::-1]
    parts_a = [frozenset(p) for p in _id_lists(loops_a)]
    parts_b = [frozenset(p) for p in _id_lists(loops_b)]
    for k in np.flatnonzero(kind[ev_a] == "one"):
        j = first_b[ev_a[k]]
        if parts_a[k] == parts_b[j] and loops_a.sides[k] == loops_b.sides[j]:
            kind[ev_a[k]] = "kept"
            match[k] = j
        else:
            kind[ev_a[k]] = "rearranged"

    status_a = np.where(kind[ev_a] == "open", "gone", kind[ev_a]).astype(str)
    status_b = np.where(kind[ev_b] == "open", "born", kind[ev_b]).astype(str)
    if la == 0:
        status_a = np.zeros(0, dtype="<U10")
    if lb == 0:
        status_b = np.zeros(0, dtype="<U10")

    counts = {"kept": int(np.sum(kind == "kept")), "merged": int(np.sum(kind == "merged")),
              "split": int(np.sum(kind == "split")),
              "rearranged": int(np.sum(kind == "rearranged")),
              "born": int(np.sum(status_b == "born")), "gone": int(np.sum(status_a == "gone"))}
    merged_away = int(np.sum((a_count - 1)[kind == "merged"]))
    split_off = int(np.sum((b_count - 1)[kind == "split"]))
    rearranged_net = int(np.sum((b_count - a_count)[kind == "rearranged"]))
    total = la + counts["born"] - counts["gone"] - merged_away + split_off + rearranged_net
    balance = {"before": la, "born": counts["born"], "gone": counts["gone"],
               "merged_away": merged_away, "split_off": split_off,
               "rearranged_net": rearranged_net, "after": lb, "holds": bool(total == lb)}
    if check and not balance["holds"]:
        raise RuntimeError(f"loop balance fails: {balance}")

    type_a = _type_index(loops_a.sides)
    type_b = _type_index(loops_b.sides)
    matrix = np.zeros((4, 4), dtype=np.int64)
    paired = np.isin(kind, ["kept", "merged", "split", "rearranged"])
    # pairs within each event: for every event, its loops before x its loops after
    a_by_ev = _group(ev_a, type_a, n_events)
    b_by_ev = _group(ev_b, type_b, n_events)
    for ev in np.flatnonzero(paired):
        ta, tb = a_by_ev[ev], b_by_ev[ev]
        ta, tb = ta[ta >= 0], tb[tb >= 0]
        if len(ta) and len(tb):
            np.add.at(matrix, (np.repeat(ta, len(tb)), np.tile(tb, len(ta))), 1)
    born_t = np.bincount(type_b[(status_b == "born") & (type_b >= 0)], minlength=4)
    gone_t = np.bincount(type_a[(status_a == "gone") & (type_a >= 0)], minlength=4)
    return LoopTransitions(status_before=status_a, status_after=status_b,
                           event_before=ev_a.astype(np.int64),
                           event_after=ev_b.astype(np.int64), match=match, counts=counts,
                           matrix=matrix, born_by_type=born_t.astype(np.int64),
                           gone_by_type=gone_t.astype(np.int64), n_before=la, n_after=lb,
                           contacts_lost=int(len(lost)), contacts_gained=int(len(gained)),
                           balance=balance)


def _id_lists(loops):
    ids = np.asarray(loops.ids)[np.asarray(loops.members)]
    off = np.asarray(loops.offsets)
    return [ids[a:b] for a, b in zip(off[:-1], off[1:])]


def _type_index(sides):
    """0..3 for L3..L6+, -1 for fewer than 3 sides."""
    s = np.asarray(sides, dtype=np.int64)
    return np.where(s < 3, -1, np.minimum(s - 3, 3))


def _group(event, values, n_events):
    order = np.argsort(event, kind="stable")
    bounds = np.searchsorted(event[order], np.arange(n_events + 1))
    vals = values[order]
    return [vals[bounds[k]:bounds[k + 1]] for k in range(n_events)]


def loop_lifetimes(series, strains=None, contacts=None):
    """How long loops live over a series of snapshots, by type.

    A loop lives from the snapshot where it appears (born, or made by a merge, a split or
    a rearrangement) to the last snapshot where it is still kept.

    Parameters
    ----------
    series : sequence of mesoloop.network.Loops
        The loops of consecutive snapshots, in order.
    strains : array_like of float, optional
        The axial strain of each snapshot (default: the snapshot number).
    contacts : sequence of array_like, optional
        Each snapshot's contacts (see :func:`track_loops`).

    Returns
    -------
    pandas.DataFrame
        One row a loop: ``type`` (of its side count at its first snapshot), ``first``,
        ``last`` (snapshot numbers), ``n_snapshots`` (how many it lives in), ``strain_span``
        (strain from its first to its last snapshot), ``from_start`` (alive at the first
        snapshot, so its birth is unseen) and ``to_end`` (alive at the last).
    """
    import pandas as pd

    series = list(series)
    if not series:
        raise InputError("no snapshots to follow", "series")
    strains = np.arange(len(series), dtype=float) if strains is None else \
        np.asarray(strains, dtype=float)
    if len(strains) != len(series):
        raise InputError(f"{len(strains)} strains for {len(series)} snapshots", "strains")
    if contacts is not None and len(contacts) != len(series):
        raise InputError(f"{len(contacts)} contact lists for {len(series)} snapshots",
                         "contacts")
    rows = []
    track = np.arange(len(series[0]))  # row of each loop of the current snapshot
    for k in range(len(series[0])):
        rows.append([_type_name(series[0].sides[k]), 0, 0])
    for s in range(1, len(series)):
        tr = track_loops(series[s - 1], series[s],
                         None if contacts is None else contacts[s - 1],
                         None if contacts is None else contacts[s])
        nxt = np.full(len(series[s]), -1, dtype=np.int64)
        kept = tr.match >= 0
        nxt[tr.match[kept]] = track[kept]
        for j in np.flatnonzero(nxt < 0):
            rows.append([_type_name(series[s].sides[j]), s, s])
            nxt[j] = len(rows) - 1
        for j in range(len(nxt)):
            rows[nxt[j]][2] = s
        track = nxt
    frame = pd.DataFrame(rows, columns=["type", "first", "last"])
    frame["n_snapshots"] = frame["last"] - frame["first"] + 1
    frame["strain_span"] = strains[frame["last"].to_numpy()] - strains[frame["first"].to_numpy()]
    frame["from_start"] = frame["first"] == 0
    frame["to_end"] = frame["last"] == len(series) - 1
    return frame


def _type_name(sides):
    s = int(sides)
    return "L<3" if s < 3 else LOOP_TYPES[min(s - 3, 3)]
