"""Checking an image recognition against the exact loops of its contact network.

This is the only module of :mod:`mesoloop.image` that uses contact data; the recognition
itself never does. Synthetic networks and image degradations for accuracy tests are in
:mod:`mesoloop.testing`.
"""

import numpy as np
import pandas as pd

from ..errors import InputError

__all__ = ["true_corners", "match_loops", "evaluate", "corner_scores", "truth_from_snapshot"]


def true_corners(network):
    """Centres of the particles with 3 or more backbone contacts (what Q-Y should find).

    Parameters
    ----------
    network : mesoloop.network.ContactNetwork

    Returns
    -------
    ndarray, shape (K, 2)
        Network coordinates of the junction particles.
    """
    c = network.contacts[network.backbone_contacts]
    deg = np.bincount(c.ravel(), minlength=network.n_particles)
    return network.positions[deg >= 3]


def match_loops(result, loops, world_to_pixel):
    """Match true loops to image domains by the domain holding each loop's interior point.

    Parameters
    ----------
    result : ImageLoops
    loops : mesoloop.network.Loops
    world_to_pixel : callable
        Network coordinates (K, 2) -> pixel (col, row) (K, 2), e.g.
        ``Rendering.world_to_pixel``.

    Returns
    -------
    pandas.DataFrame
        One row per true loop: ``true_sides, true_junction_sides, true_area, label,
        status`` ("matched", "merged": its domain holds another true loop too, "missed":
        its point is on the outer region or outside the image), and the image columns
        ``sides, junction_sides, area_px, border`` for matched loops.
    """
    px = np.asarray(world_to_pixel(loops.point), dtype=np.float64)
    h, w = result.labels.shape
    col = np.round(px[:, 0]).astype(np.int64)
    row = np.round(px[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    lab = np.zeros(len(px), np.int64)
    lab[inside] = result.labels[row[inside], col[inside]]
    table = result.table.set_index("label")
    known = np.isin(lab, table.index.to_numpy())
    hits = pd.Series(lab[known]).value_counts()
    status = np.where(~known, "missed", "matched").astype(object)
    shared = known & np.isin(lab, hits.index[hits.to_numpy() > 1].to_numpy())
    status[shared] = "merged"
    out = pd.DataFrame({
        "true_sides": loops.sides, "true_junction_sides": loops.junction_sides,
        "true_area": loops.area, "label": lab, "status": status,
    })
    sel = table.reindex(lab)
    for c in ("sides", "junction_sides", "area_px", "border"):
        out[c] = sel[c].to_numpy()
    return out


def evaluate(result, loops, world_to_pixel, px_per_m, *, include_border=False):
    """Per-loop accuracy of an image recognition against the exact loops.

    Parameters
    ----------
    result : ImageLoops
    loops : mesoloop.network.Loops
    world_to_pixel : callable
    px_per_m : float
        Scale of the image, for the area error.
    include_border : bool
        Count loops whose domain is cut by the image border.

    Returns
    -------
    summary : dict
        ``n_true``, ``n_matched``, ``n_merged``, ``n_missed``, ``n_split`` (image domains
        that hold no true loop point: pieces of a split loop or spurious domains),
        ``junction_accuracy`` (fraction of matched loops whose ``junction_sides`` equals the
        true ``junction_sides``), ``sides_accuracy`` (image ``sides`` against the true
        ``sides``, meaningful in the bend-aware mode), ``sides_definition``,
        ``area_error_median`` and ``area_error_p95`` (absolute relative error of the area).
    per_loop : pandas.DataFrame
        :func:`match_loops` with ``junction_ok``, ``sides_ok`` and ``area_error`` added.
    """
    if not (px_per_m and px_per_m > 0):
        raise InputError(f"px_per_m must be positive, not {px_per_m}")
    m = match_loops(result, loops, world_to_pixel)
    ok = m["status"] == "matched"
    if not include_border:
        ok &= ~m["border"].fillna(False).astype(bool)
    m["junction_ok"] = ok & (m["junction_sides"] == m["true_junction_sides"])
    m["sides_ok"] = ok & (m["sides"] == m["true_sides"])
    m["area_error"] = np.where(ok, m["area_px"] / px_per_m**2 / m["true_area"] - 1.0, np.nan)
    t = result.table
    hit = set(m["label"].tolist())
    cand = t if include_border else t[~t["border"]]
    n_split = int((~cand["label"].isin(hit)).sum())
    n_ok = int(ok.sum())
    err = np.abs(m.loc[ok, "area_error"].to_numpy())
    summary = {
        "n_true": int(len(m)),
        "n_evaluated": n_ok,
        "n_matched": int((m["status"] == "matched").sum()),
        "n_merged": int((m["status"] == "merged").sum()),
        "n_missed": int((m["status"] == "missed").sum()),
        "n_split": n_split,
        "junction_accuracy": float(m["junction_ok"].sum() / n_ok) if n_ok else float("nan"),
        "sides_accuracy": float(m["sides_ok"].sum() / n_ok) if n_ok else float("nan"),
        "sides_definition": str(result.table["sides_definition"].iloc[0])
        if len(result.table) else None,
        "area_error_median": float(np.median(err)) if n_ok else float("nan"),
        "area_error_p95": float(np.percentile(err, 95)) if n_ok else float("nan"),
    }
    return summary, m


def corner_scores(detected, truth, radius):
    """Recall and precision of detected corners, one-to-one within ``radius`` pixels.

    Pairs are matched greedily from the closest; each true corner and each detection is
    used at most once.

    Parameters
    ----------
    detected : ndarray, shape (D, 2)
        Detected corners (col, row).
    truth : ndarray, shape (T, 2)
        True corners (col, row).
    radius : float
        Largest distance of a match, pixels.

    Returns
    -------
    dict
        ``n_detected``, ``n_true``, ``n_hit``, ``recall``, ``precision``.
    """
    from scipy.spatial import cKDTree

    det = np.asarray(detected, dtype=np.float64).reshape(-1, 2)
    tru = np.asarray(truth, dtype=np.float64).reshape(-1, 2)
    hit = 0
    if len(det) and len(tru):
        pairs = cKDTree(tru).sparse_distance_matrix(cKDTree(det), radius, output_type="ndarray")
        order = np.argsort(pairs["v"], kind="stable")
        used_t = np.zeros(len(tru), bool)
        used_d = np.zeros(len(det), bool)
        for i, j in zip(pairs["i"][order], pairs["j"][order]):
            if not used_t[i] and not used_d[j]:
                used_t[i] = used_d[j] = True
                hit += 1
    return {
        "n_detected": int(len(det)), "n_true": int(len(tru)), "n_hit": hit,
        "recall": hit / len(tru) if len(tru) else float("nan"),
        "precision": hit / len(det) if len(det) else float("nan"),
    }


def truth_from_snapshot(truth, image_path, result, *, px_per_m=None, px_per_diameter=None,
                        margin_px=10):
    """Truth for one image from contact data, for :func:`mesoloop.image.output.write_results`.

    Parameters
    ----------
    truth : path
        A snapshot ``.npz`` (the run-directory format), or a folder holding
        ``<stem>.npz`` for each image.
    image_path : path
    result : ImageLoops
    px_per_m, px_per_diameter, margin_px
        The options the image was rendered with (:func:`mesoloop.network.render_network`);
        the rendering is redone to get its pixel mapping, and must have the image's size.
        When neither scale is given and the image file holds the mapping of a mesoloop
        rendering (``result.rendering``), that mapping is used and nothing is redrawn.

    Returns
    -------
    dict
        ``loops``, ``world_to_pixel``, ``px_per_m``, ``corners`` (true corners in pixels).
    """
    from pathlib import Path

    from ..network import Rendering, find_loops, read_snapshot, render_network

    truth = Path(truth)
    src = truth / f"{Path(image_path).stem}.npz" if truth.is_dir() else truth
    net = read_snapshot(src)
    stored = result.rendering
    if px_per_m is None and px_per_diameter is None and stored is not None:
        rend = Rendering(np.empty((0, 0), np.uint8), stored["px_per_m"],
                         np.array(stored["origin"]), stored["margin_px"])
        # the rendering put the extent of the centres between the margins (its far side
        # within a pixel, the size being rounded up): contact data of another network would
        # not fit
        far = np.array([result.shape[1], result.shape[0]]) - 1.0 - rend.margin
        px = rend.world_to_pixel(net.positions) if net.n_particles else np.zeros((1, 2))
        if (net.n_particles == 0 or np.abs(px.min(axis=0) - rend.margin).max() > 0.01
                or np.abs(px.max(axis=0) - far).max() > 1.01):
            raise InputError(f"contact data {src} does not match the pixel mapping stored "
                             "in the image (another network?)", image_path)
    else:
        rend = render_network(net, px_per_m=px_per_m, px_per_diameter=px_per_diameter,
                              margin_px=margin_px)
    if rend.image.size and rend.image.shape != result.shape:
        raise InputError(f"contact data {src} rendered with these options gives "
                         f"{rend.image.shape[1]}x{rend.image.shape[0]} px, the image is "
                         f"{result.shape[1]}x{result.shape[0]}; pass the render options",
                         image_path)
    return {"loops": find_loops(net), "world_to_pixel": rend.world_to_pixel,
            "px_per_m": rend.px_per_m,
            "corners": rend.world_to_pixel(true_corners(net))}


def _umeyama(src, dst, reflect):
    """Least-squares similarity dst ~ s R src + t (Umeyama 1991); R a rotation, or a
    rotation times a reflection when ``reflect``."""
    ms, md = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - ms, dst - md
    cov = b.T @ a / len(src)
    u, sig, vt = np.linalg.svd(cov)
    d = np.ones(2)
    want = -1.0 if reflect else 1.0
    if np.sign(np.linalg.det(u @ vt)) != want:
        d[-1] = -1.0
    rot = u @ np.diag(d) @ vt
    var = (a ** 2).sum() / len(src)
    s = float((sig * d).sum() / var) if var > 0 else 1.0
    return s, rot, md - s * rot @ ms


def _coarse_rotation(pn, qn, steps):
    """The rotation (with or without a reflection) of the normalised data points that
    best meets the normalised image points: the median distance to the nearest one."""
    from scipy.spatial import cKDTree

    tree = cKDTree(pn)
    best = None
    for reflect in (False, True):
        f = np.array([1.0, -1.0 if reflect else 1.0])
        for th in np.linspace(0.0, 2 * np.pi, steps, endpoint=False):
            c, s = np.cos(th), np.sin(th)
            rot = np.array([[c, -s], [s, c]]) @ np.diag(f)
            cost = float(np.median(tree.query(qn @ rot.T)[0]))
            if best is None or cost < best[0]:
                best = (cost, reflect, rot)
    return best[1], best[2]


def _closest_points(p, q, s, rot, t, reflect, spacing, iterations):
    """Iterated closest points: pairs that are each other's nearest neighbour within
    half the spacing, refitted by least squares, until the pairs stop changing."""
    from scipy.spatial import cKDTree

    tree = cKDTree(p)
    pairs = np.zeros((0, 2), np.int64)
    for _ in range(iterations):
        m = q @ (s * rot).T + t
        d, j = tree.query(m)
        back = cKDTree(m).query(p)[1]
        keep = (back[j] == np.arange(len(q))) & (d < 0.5 * spacing)
        if keep.sum() < 3:
            break
        new = np.column_stack([np.flatnonzero(keep), j[keep]])
        s, rot, t = _umeyama(q[new[:, 0]], p[new[:, 1]], reflect)
        if len(new) == len(pairs) and np.array_equal(new, pairs):
            break
        pairs = new
    return s, rot, t, pairs


def fit_similarity(image_xy, data_xy, *, steps=120, iterations=30):
    """The similarity transform (scale, rotation, reflection, shift) that carries a
    network's junction particles onto an image's corners, without known pairs.

    Both point sets are centred and scaled to unit RMS radius; every rotation in
    ``360 / steps`` degree steps, with and without a reflection (image rows grow
    downwards), is scored by the median distance from each corner to the nearest
    particle; the best one is refined by iterated closest points (pairs that are each
    other's nearest neighbour, least squares by :func:`_umeyama`).

    Parameters
    ----------
    image_xy : ndarray, shape (P, 2)
        Corners in the image (col, row), pixels.
    data_xy : ndarray, shape (Q, 2)
        Centres of the junction particles, the data's coordinates.

    Returns
    -------
    dict
        ``scale`` (pixels per data unit), ``rotation`` (2 x 2), ``shift`` (2,),
        ``reflected``, ``pairs`` (points paired at the end), ``rms_px`` (their RMS
        distance), ``spacing_px`` (median distance between neighbouring corners) and
        ``ok`` (at least 3 pairs and half the smaller set paired within a quarter of the
        spacing); and ``to_pixel``, a callable for :func:`evaluate`.
    """
    from scipy.spatial import cKDTree

    p = np.asarray(image_xy, np.float64).reshape(-1, 2)
    q = np.asarray(data_xy, np.float64).reshape(-1, 2)
    if len(p) < 3 or len(q) < 3:
        raise InputError(f"too few junctions to fit a mapping ({len(p)} corners in the "
                         f"image, {len(q)} junction particles in the data)")
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    pr = np.sqrt(((p - pc) ** 2).sum(axis=1).mean())
    qr = np.sqrt(((q - qc) ** 2).sum(axis=1).mean())
    if pr == 0 or qr == 0:
        raise InputError("the junctions are all at one point: no mapping can be fitted")
    reflect, rot = _coarse_rotation((p - pc) / pr, (q - qc) / qr, steps)
    s = pr / qr
    t = pc - s * rot @ qc
    spacing = float(np.median(cKDTree(p).query(p, k=2)[0][:, 1]))
    s, rot, t, pairs = _closest_points(p, q, s, rot, t, reflect, spacing, iterations)
    m = q @ (s * rot).T + t
    d = np.hypot(*(m[pairs[:, 0]] - p[pairs[:, 1]]).T) if len(pairs) else np.zeros(0)
    rms = float(np.sqrt((d ** 2).mean())) if len(d) else float("inf")
    ok = bool(len(pairs) >= 3 and len(pairs) >= 0.5 * min(len(p), len(q))
              and rms <= 0.25 * spacing)
    mat = s * rot
    shift = t.copy()

    def to_pixel(xy):
        return np.asarray(xy, np.float64) @ mat.T + shift

    return {"scale": float(s), "rotation": rot.tolist(), "shift": shift.tolist(),
            "reflected": bool(reflect), "pairs": int(len(pairs)), "rms_px": rms,
            "spacing_px": spacing, "ok": ok, "to_pixel": to_pixel}


def _type_counts(sides):
    from ..indexes import loop_types

    types = loop_types(np.asarray(sides, np.int64))
    counts = {k: int((types == k).sum()) for k in ("L<3", "L3", "L4", "L5", "L6+")}
    n = sum(counts[k] for k in ("L3", "L4", "L5", "L6+"))
    frac = {k: (counts[k] / n if n else 0.0) for k in ("L3", "L4", "L5", "L6+")}
    return {"n": int(len(types)), "n_loops": n, "counts": counts, "number_fraction": frac}


def compare_counts(result, loops, *, include_border=False):
    """Loop counts of an image against the exact loops, with no mapping between them.

    The image's domains (the outer region left out, and those cut by the border unless
    ``include_border``) and the exact loops are counted by type of the same side count:
    ``junction_sides`` (particles with 3 or more contacts: what a Q-Y corner is), or
    ``sides`` in the bend-aware mode.

    Returns
    -------
    dict
        ``sides_definition``; ``image`` and ``exact``, each with ``n`` (all loops,
        under 3 sides included), ``n_loops`` (3 or more sides), ``counts`` keyed ``L<3,
        L3, L4, L5, L6+`` and ``number_fraction`` keyed ``L3 .. L6+``; ``equal`` (every
        count equal).
    """
    t = result.columns
    bends = bool(result.params.get("bends"))
    use = np.ones(len(t["sides"]), bool) if include_border else ~t["border"]
    img = _type_counts((t["sides"] if bends else t["junction_sides"])[use])
    exact = _type_counts(loops.sides if bends else loops.junction_sides)
    return {"sides_definition": "particles" if bends else "junction", "image": img,
            "exact": exact, "equal": img["counts"] == exact["counts"]}


def _pick_frame(fmt, truth, image_path, source):
    """The frame of registry-format contact data that goes with an image: the only one,
    or the one whose step is the last number in the image's name."""
    import re
    from pathlib import Path

    from ..network.formats import list_frames, read_frame

    inputs = [truth] if isinstance(truth, (str, Path)) else list(truth)
    frames = list_frames(fmt, inputs)
    if len(frames) == 1:
        return read_frame(fmt, inputs)
    digits = re.findall(r"\d+", Path(image_path).stem)
    want = int(digits[-1]) if digits else None
    hits = [f for f in frames if f.step == want]
    if len(hits) != 1:
        raise InputError(f"the contact data {source} hold {len(frames)} frames; none "
                         f"{'or several ' if hits else ''}has the step {want} that ends "
                         "the image's name", image_path)
    return read_frame(fmt, inputs, frame=hits[0].index)


def truth_from_registry(truth, image_path, result, *, fmt, px_per_m=None,
                        px_per_diameter=None, margin_px=10):
    """Truth for one image from contact data of any format of the registry.

    The frame is the only one of ``truth``, or the one whose step is the last number in
    the image's name (``Contacts_Step09-0003.jpg`` -> step 3). Loop counts are always
    compared (:func:`compare_counts`). Per loop: with ``px_per_m`` or
    ``px_per_diameter`` the image is taken as a mesoloop rendering of those options;
    otherwise the mapping is fitted (:func:`fit_similarity`: the junction particles'
    centres onto the image's corners), and when the fit is poor no per-loop scores are
    given.

    Returns
    -------
    dict
        For :func:`mesoloop.image.output.write_results`: ``loops``, ``mapping`` (how the
        coordinates were mapped, the fit's numbers), and ``world_to_pixel``, ``px_per_m``,
        ``corners`` (None when there is no mapping).
    """
    from ..network import find_loops, render_network

    net = _pick_frame(fmt, truth, image_path, truth)
    loops = find_loops(net)
    out = {"loops": loops, "world_to_pixel": None, "px_per_m": None, "corners": None}
    if px_per_m is not None or px_per_diameter is not None:
        rend = render_network(net, px_per_m=px_per_m, px_per_diameter=px_per_diameter,
                              margin_px=margin_px)
        out.update(world_to_pixel=rend.world_to_pixel, px_per_m=rend.px_per_m,
                   corners=rend.world_to_pixel(true_corners(net)),
                   mapping={"method": "rendering", "px_per_m": rend.px_per_m})
        return out
    junctions = true_corners(net)
    try:
        fit = fit_similarity(result.corners, junctions)
    except InputError as exc:
        out["mapping"] = {"method": "none", "reason": str(exc)}
        return out
    to_pixel = fit.pop("to_pixel")
    fit = {"method": "fitted similarity", **fit}
    out["mapping"] = fit
    if fit["ok"]:
        out.update(world_to_pixel=to_pixel, px_per_m=fit["scale"],
                   corners=to_pixel(junctions))
    return out
