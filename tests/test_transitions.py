"""Loop transitions: built cases with exact answers, and area conservation on random ones."""

import numpy as np
import pytest

from mesoloop.network import ContactNetwork, find_loops
from mesoloop.transitions import loop_lifetimes, track_loops
from tests.network.lattices import random_planar, triangular

H = np.sqrt(3) / 2
RHOMBUS = np.array([[0, 0], [1, 0], [0.5, H], [1.5, H]], float)  # a, b, c, d


def _loops(xy, contacts, ids=None):
    net = ContactNetwork(xy, np.full(len(xy), 0.5), np.asarray(contacts), ids=ids)
    return find_loops(net), net


def test_contact_lost_between_two_l3_gives_one_l4():
    a, _ = _loops(RHOMBUS, [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]])
    b, _ = _loops(RHOMBUS, [[0, 1], [0, 2], [1, 3], [2, 3]])
    assert sorted(a.sides) == [3, 3] and list(b.sides) == [4]
    tr = track_loops(a, b)
    assert tr.counts == {"kept": 0, "merged": 1, "split": 0, "rearranged": 0, "born": 0,
                         "gone": 0}
    assert list(tr.status_before) == ["merged", "merged"]
    assert list(tr.status_after) == ["merged"]
    want = np.zeros((4, 4), int)
    want[0, 1] = 2  # both L3 -> the L4
    assert np.array_equal(tr.matrix, want)
    assert tr.contacts_lost == 1 and tr.contacts_gained == 0
    assert tr.balance_holds and tr.balance["merged_away"] == 1
    assert np.allclose(tr.rates(0.01), want / 0.01)


def test_contact_gained_in_an_l4_gives_two_l3():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    a, _ = _loops(sq, [[0, 1], [1, 2], [2, 3], [3, 0]])
    b, _ = _loops(sq, [[0, 1], [1, 2], [2, 3], [3, 0], [0, 2]])
    tr = track_loops(a, b)
    assert tr.counts == {"kept": 0, "merged": 0, "split": 1, "rearranged": 0, "born": 0,
                         "gone": 0}
    want = np.zeros((4, 4), int)
    want[1, 0] = 2
    assert np.array_equal(tr.matrix, want)
    assert list(tr.status_after) == ["split", "split"]
    assert tr.balance_holds and tr.balance["split_off"] == 1


def test_lattice_one_contact_lost_the_rest_kept_and_ids_not_indices():
    xy, c, _ = triangular(6, 6)
    a, net = _loops(xy, c)
    # an interior contact: both of its loops merge, every other loop is kept
    inner = [k for k, (i, j) in enumerate(c) if 0 < xy[i, 1] < xy[:, 1].max()
             and 0 < xy[j, 1] < xy[:, 1].max() and xy[i, 1] == xy[j, 1]
             and 1 < xy[i, 0] < 4][0]
    # the second snapshot lists its particles in another order, with the same ids
    perm = np.random.default_rng(1).permutation(len(xy))
    inv = np.argsort(perm)
    c_b = np.delete(c, inner, axis=0)
    b, _ = _loops(xy[perm], inv[c_b], ids=np.arange(len(xy))[perm])
    tr = track_loops(a, b)
    assert tr.counts["merged"] == 1 and tr.counts["kept"] == len(a) - 2
    assert tr.counts["born"] == tr.counts["gone"] == tr.counts["split"] == 0
    assert tr.matrix[0, 0] == len(a) - 2 and tr.matrix[0, 1] == 2
    kept = np.flatnonzero(tr.match >= 0)
    for k in kept:
        assert set(a.ids[a.particles[k]]) == set(b.ids[b.particles[tr.match[k]]])


def test_opened_loop_is_gone_closed_one_born():
    a, _ = _loops(RHOMBUS, [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]])
    # the outer contact 1-3 lost: the loop b-c-d opens to the outside
    b, _ = _loops(RHOMBUS, [[0, 1], [0, 2], [1, 2], [2, 3]])
    tr = track_loops(a, b)
    assert tr.counts == {"kept": 1, "merged": 0, "split": 0, "rearranged": 0, "born": 0,
                         "gone": 1}
    assert tr.gone_by_type.tolist() == [1, 0, 0, 0]
    back = track_loops(b, a)
    assert back.counts["born"] == 1 and back.counts["kept"] == 1
    assert back.born_by_type.tolist() == [1, 0, 0, 0]
    assert tr.balance_holds and back.balance_holds


@pytest.mark.parametrize("seed", range(8))
def test_random_changes_balance_and_conserve_area(seed):
    # the same positions, contacts lost and gained at random: every event that stays off
    # the outside covers the same area before and after (an independent geometric check)
    rng = np.random.default_rng(seed)
    xy, full, _ = random_planar(120, 1.0, seed)
    ca = full[rng.random(len(full)) < 0.85]
    cb = full[rng.random(len(full)) < 0.85]
    a, net_a = _loops(xy, ca)
    b, net_b = _loops(xy, cb)
    tr = track_loops(a, b, net_a.contacts, net_b.contacts)
    assert tr.balance_holds
    n_events = max(tr.event_before.max(initial=-1), tr.event_after.max(initial=-1)) + 1
    area_a = np.bincount(tr.event_before, weights=a.area, minlength=n_events)
    area_b = np.bincount(tr.event_after, weights=b.area, minlength=n_events)
    open_ev = set(tr.event_before[tr.status_before == "gone"]) | \
        set(tr.event_after[tr.status_after == "born"])
    inner = [e for e in range(n_events) if e not in open_ev]
    assert len(inner) > 10
    assert np.allclose(area_a[inner], area_b[inner], rtol=1e-9, atol=1e-12)
    assert sum(tr.counts[k] for k in ("merged", "split", "rearranged")) > 0
    # each loop is in exactly one status, and the statuses say the events
    assert len(tr.status_before) == len(a) and len(tr.status_after) == len(b)
    assert tr.counts["kept"] == int((tr.match >= 0).sum())


def test_lifetimes():
    l0, _ = _loops(RHOMBUS, [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]])  # two L3
    l1, _ = _loops(RHOMBUS, [[0, 1], [0, 2], [1, 2], [2, 3]])  # one L3 kept, one gone
    l2, _ = _loops(RHOMBUS, [[0, 1], [0, 2], [1, 3], [2, 3]])  # an L4 (the L3 opened)
    life = loop_lifetimes([l0, l1, l1, l2], strains=[0.0, 0.01, 0.02, 0.03])
    assert sorted(life["n_snapshots"].tolist()) == [1, 1, 3]
    long = life[life["n_snapshots"] == 3].iloc[0]
    assert long["type"] == "L3" and long["strain_span"] == pytest.approx(0.02)
    assert bool(long["from_start"]) and not bool(long["to_end"])
    last = life[life["first"] == 3].iloc[0]
    assert last["type"] == "L4" and bool(last["to_end"])


def test_dangling_particle_closing_a_loop_splits_it():
    # particle 4 hangs inside the square by one contact (on no loop walk); a second contact
    # divides the square: a split, not a loop born from the outside
    xy = np.array([[0, 0], [2, 0], [2, 2], [0, 2], [1, 1]], float)
    ring = [[0, 1], [1, 2], [2, 3], [3, 0]]
    a, net_a = _loops(xy, ring + [[0, 4]])
    b, net_b = _loops(xy, ring + [[0, 4], [4, 2]])
    tr = track_loops(a, b, net_a.contacts, net_b.contacts)
    assert tr.counts["split"] == 1 and tr.counts["born"] == 0 and tr.counts["gone"] == 0
    assert tr.matrix[1].tolist() == [0, 2, 0, 0]  # L4 -> two L4 (0-1-2-4, 0-4-2-3)


def _datasim_frames(shared_dir, tmp_path):
    import os

    from mesoloop.network import read_rigidlibrary

    src = shared_dir / "data" / "rigidlibrary" / "DataSimSeries"
    if not src.is_dir():
        pytest.skip(f"{src} is absent")
    nets = []
    for k in range(5000, 5011):
        f = tmp_path / str(k)
        f.mkdir()
        for name in (f"PosVel{k}.dat", f"Contact{k}.dat", "Parameters_final.dat",
                     "posinit.dat"):
            os.symlink(src / name, f / name)  # one frame a folder, the data not copied
        nets.append(read_rigidlibrary(f))
    return nets


@pytest.mark.shared
def test_rigidlibrary_sheared_series_balance(shared_dir, tmp_path):
    nets = _datasim_frames(shared_dir, tmp_path)
    loops = [find_loops(n) for n in nets]
    total = np.zeros((4, 4), int)
    for k in range(1, len(nets)):
        tr = track_loops(loops[k - 1], loops[k], nets[k - 1].contacts, nets[k].contacts)
        assert tr.balance_holds
        assert tr.n_before == len(loops[k - 1]) and tr.n_after == len(loops[k])
        # a torus has no outside: nothing is born or gone, only merged and split
        assert tr.counts["born"] == tr.counts["gone"] == 0
        assert tr.counts["kept"] >= len(loops[k]) - 10
        total += tr.matrix
    assert np.trace(total) > 0.98 * total.sum()
