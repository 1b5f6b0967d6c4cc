"""Files written for recognised images: loop tables, summaries, overlays, step images.

``OUT/<stem>/loops.csv``, ``summary.json``, ``overlay.png`` for each image, the images
I-VI with ``steps``, the Figure 9-like comparison with ``compare``, and one
``OUT/indexes.csv`` with a row per image (:func:`process_images`). Everything for an image
is computed before its first file is written, and every file is written atomically.
"""

import glob
import io
import json
import sys
from pathlib import Path

import numpy as np

from .._csv import write_columns
from .._io import provenance, write_bytes, write_csv, write_json
from ..errors import InputError
from ..indexes import index_columns
from ..rundir import INDEXES, INDEXES_META

__all__ = ["summarize", "overlay_image", "step_images", "write_results", "process_images",
           "expand_inputs", "TYPE_COLOURS"]

#: Overlay colours (RGB) by loop type.
TYPE_COLOURS = {"L<3": (150, 150, 150), "L3": (228, 26, 28), "L4": (77, 175, 74),
                "L5": (55, 126, 184), "L6+": (255, 200, 0)}
_BORDER = (225, 225, 225)
_OUTER = (255, 255, 255)


def summarize(result, *, include_border=False):
    """The summary of one recognition (what ``summary.json`` holds, less provenance).

    Parameters
    ----------
    result : ImageLoops
        From :func:`mesoloop.image.recognize`.
    include_border : bool, optional
        Count the loops cut by the image border too.

    Returns
    -------
    dict
        ``n_loops`` (loops of 3 or more sides counted), ``n_small`` (under 3 sides, counted
        apart), ``n_border`` (cut by the image border, left out unless
        ``include_border``), ``n_outer``, ``number_fraction`` and ``area_fraction`` keyed
        ``L3, L4, L5, L6+``, ``counts``, ``sides_definition``, ``area_unit``, image facts.
    """
    from ..indexes import loop_indexes

    t = result.columns
    n = result.n_loops
    use = np.ones(n, bool) if include_border else ~t["border"]
    area = t["area"] if result.px_per_m else t["area_px"]
    idx = loop_indexes(t["sides"], area.astype(float), include=use)
    h, w = result.shape
    return {
        "image": result.source,
        "width_px": int(w), "height_px": int(h),
        "n_loops": idx["n_loops"],
        "n_small": idx["n_small"],
        "n_border": int(t["border"].sum()),
        "n_outer": int(len(result.outer)),
        "border_included": bool(include_border),
        "sides_definition": (str(t["sides_definition"][0]) if n else
                             ("particles" if result.params.get("bends") else "junction")),
        "number_fraction": idx["number_fraction"],
        "area_fraction": idx["area_fraction"],
        "counts": idx["counts"],
        "area_unit": "m^2" if result.px_per_m else "px",
        "area_total": idx["area_total"],
        "n_corners": int(len(result.corners)),
        "n_bends": int(t["bends"].sum()) if n else 0,
        "threshold": result.threshold,
        "inverted": bool(result.inverted),
        "line_width_px": result.params.get("line_width_px"),
        **_lines_entry(result),
    }


def _lines_entry(result):
    # only where the lines were not taken by darkness as before: the summaries of
    # mesoloop's own renders and of plain figures keep their keys
    p = result.params
    if "colour" not in p:
        return {}
    out = {"lines": result.lines_used, "colour_lines": p.get("colour_lines")}
    if "lines_fallback" in p:
        out["lines_fallback"] = p["lines_fallback"]
    return out


def _with_mask(index, palette, line):
    """The line mask (black on white) to the left of an indexed overlay, 8 px apart."""
    h, w = index.shape
    black = int(np.flatnonzero((palette == 0).all(axis=1))[0])
    white = int(np.flatnonzero((palette == 255).all(axis=1))[0])
    out = np.full((h, 2 * w + 8), white, np.uint8)
    out[:, :w] = np.where(line, black, white)
    out[:, w + 8:] = index
    return out


def _colour_table(result):
    n = int(result.labels.max())
    lut = np.zeros((n + 1, 3), np.uint8)
    t = result.columns
    for typ, col in TYPE_COLOURS.items():
        lut[t["label"][t["type"] == typ]] = col
    lut[t["label"][t["border"]]] = _BORDER
    lut[result.outer] = _OUTER
    return lut


def _dots(img, xy, colour, r=1):
    """Paint a (2r + 1)-pixel square of ``colour`` at each rounded (x, y), clipped to the
    image; ``img`` is (H, W) palette indices or (H, W, 3) colours."""
    h, w = img.shape[:2]
    xy = np.round(np.asarray(xy).reshape(-1, 2)).astype(int)
    # one fancy-index assignment per offset instead of a Python loop over the corners
    # (tens of thousands in a large image); the squares are the same in any order since
    # they all get one colour
    for dy in range(-r, r + 1):
        y = xy[:, 1] + dy
        for dx in range(-r, r + 1):
            x = xy[:, 0] + dx
            ok = (y >= 0) & (y < h) & (x >= 0) & (x < w)
            img[y[ok], x[ok]] = colour


def overlay_image(result, *, indexed=False):
    """Figure 10c: loops coloured by type, lines dark, corners (black) and bends (magenta).

    Parameters
    ----------
    result : ImageLoops
    indexed : bool
        Return palette indices and the palette instead of colours (what
        :func:`write_results` writes, as an indexed PNG: a third of the data of RGB).

    Returns
    -------
    ndarray of uint8, shape (H, W, 3)
        The colours; or, with ``indexed``, ``(index, palette)``: ndarray of uint8, shape
        (H, W), and ndarray of uint8, shape (K, 3), K <= 256, with
        ``palette[index]`` the colours.
    """
    from . import _kernels

    lut = _colour_table(result)
    # the few colours in use (at most the 5 types, border, outer and black); each
    # label's colour is then an index, and a line pixel's the index of its darkened copy
    key = (lut[:, 0].astype(np.uint32) << 16) | (lut[:, 1].astype(np.uint32) << 8) | lut[:, 2]
    keys, cls = np.unique(key, return_inverse=True)  # 1-D: far quicker than axis=0
    colours = np.column_stack([keys >> 16, (keys >> 8) & 255, keys & 255]).astype(np.uint8)
    k = len(colours)
    # the same arithmetic as darkening each line pixel: uint8 * 0.35, truncated
    dark = (colours * 0.35).astype(np.uint8)
    dots = np.array([(0, 0, 0), (255, 255, 255), (200, 0, 200)], np.uint8)
    palette = np.concatenate([colours, dark, dots])
    index = np.empty(result.labels.shape, np.uint8)
    _kernels.overlay_indices(result.labels, result.line, cls.reshape(-1).astype(np.uint8),
                             k, index)
    _dots(index, result.corners, 2 * k, r=2)
    _dots(index, result.corners, 2 * k + 1, r=0)
    if len(result.bends):
        _dots(index, result.bends, 2 * k + 2, r=2)
    if indexed:
        return index, palette
    return palette[index]


def _scatter_lut(n, seed=1):
    rng = np.random.default_rng(seed)
    lut = rng.integers(40, 256, (n + 1, 3)).astype(np.uint8)
    lut[0] = 0
    return lut


def step_images(result, probe=None):
    """The paper's images I-VI of one recognition, as RGB arrays.

    I: domains white, lines black. II: each domain its own colour, lines black. III: the
    domains after the lines are given away. IV: III dimmed with the corner pixels white.
    V: the corners only, one colour each. VI: each domain shaded by the number of corners
    it received, corners marked.

    Parameters
    ----------
    result : ImageLoops
        From :func:`mesoloop.image.recognize` (its labels, lines and corners).
    probe : int, optional
        Not used: the corners are the result's own.

    Returns
    -------
    dict of str -> ndarray of uint8, shape (H, W, 3)
    """
    lab = result.labels
    n = int(lab.max())
    lut = _scatter_lut(n)
    out = {}
    img1 = np.where(result.line, 0, 255).astype(np.uint8)
    out["I"] = np.repeat(img1[..., None], 3, axis=2)
    img2 = lut[lab]
    img2[result.line] = 0
    out["II"] = img2
    img3 = lut[lab]
    out["III"] = img3
    img4 = (img3 // 3).astype(np.uint8)
    flat4 = img4.reshape(-1, 3)
    flat4[result.corner_pixels] = 255
    out["IV"] = img4
    img5 = np.zeros_like(img3)
    clut = _scatter_lut(max(len(result.corners), 1), seed=2)[1:]
    img5.reshape(-1, 3)[result.corner_pixels] = clut[result.corner_ids % len(clut)]
    out["V"] = img5
    recv = np.zeros(n + 1, np.int64)
    t = result.columns
    recv[t["label"]] = t["junction_sides"]
    shade = np.clip(40 + 30 * recv, 0, 255).astype(np.uint8)
    img6 = np.repeat(shade[lab][..., None], 3, axis=2)
    img6.reshape(-1, 3)[result.corner_pixels] = (255, 0, 0)
    out["VI"] = img6
    return out


def _png_bytes(img, palette=None):
    """PNG file contents of an RGB image, or of palette indices with their ``palette``.

    An indexed image is written here (8-bit palette PNG: signature, IHDR, PLTE, one IDAT,
    IEND; filter 0 on every row) with zlib level 1 and run-length matching: the overlay's
    long runs of one index make a smaller file than the RGB one at Pillow's default level,
    in about a tenth of its time on a 16-megapixel overlay.
    """
    if palette is None:
        from PIL import Image

        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="PNG")
        return buf.getvalue()
    import struct
    import zlib

    h, w = img.shape
    palette = np.asarray(palette, np.uint8)
    if not 1 <= len(palette) <= 256:
        raise ValueError(f"a PNG palette holds 1 to 256 colours, not {len(palette)}")
    rows = np.empty((h, w + 1), np.uint8)
    rows[:, 0] = 0  # filter type None
    rows[:, 1:] = img
    z = zlib.compressobj(1, zlib.DEFLATED, 15, 9, zlib.Z_RLE)
    data = z.compress(rows) + z.flush()
    del rows

    def chunk(kind, body):
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(body, zlib.crc32(kind))))

    return b"".join([b"\x89PNG\r\n\x1a\n",
                     chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 3, 0, 0, 0)),
                     chunk(b"PLTE", palette.tobytes()), chunk(b"IDAT", data),
                     chunk(b"IEND", b"")])


def _compare_figure(result, methods, scores):
    # a bare Figure renders with Agg by itself: no pyplot, no global backend switch
    from matplotlib.figure import Figure

    from .baselines import grey_assigned

    grey = grey_assigned(result.labels)
    fig = Figure(figsize=(4 * len(methods), 4.4), dpi=110)
    for k, (name, xy) in enumerate(methods.items()):
        ax = fig.add_subplot(1, len(methods), k + 1)
        ax.imshow(grey, cmap="gray", interpolation="nearest")
        if len(xy):
            ax.plot(xy[:, 0], xy[:, 1], ".", ms=3,
                    color={"Q-Y": "yellow", "FAST": "blue", "Harris": "lime",
                           "SUSAN": "red"}.get(name, "cyan"))
        title = f"{name}: {len(xy)} corners"
        if scores and name in scores:
            s = scores[name]
            title += f"\nrecall {s['recall']:.3f}, precision {s['precision']:.3f}"
        ax.set_title(title, fontsize=9)
        ax.set_axis_off()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def compare_corners(result, true_xy=None, radius=None):
    """Q-Y, FAST, Harris and SUSAN corners on the same Image III, and their scores.

    Parameters
    ----------
    result : ImageLoops
    true_xy : ndarray, shape (T, 2), optional
        True corners (col, row) in pixels.
    radius : float, optional
        Match distance; default the line width plus twice the probe distance.

    Returns
    -------
    methods : dict of name -> ndarray (K, 2)
    scores : dict of name -> dict or None
    """
    from .baselines import BASELINES, grey_assigned
    from .evaluate import corner_scores

    grey = grey_assigned(result.labels)
    methods = {"Q-Y": result.corners}
    for name, fn in BASELINES.items():
        methods[name] = fn(grey)
    scores = None
    if true_xy is not None:
        if radius is None:
            radius = result.params.get("line_width_px", 2.0) + 2 * result.params["probe"]
        scores = {k: corner_scores(v, true_xy, radius) for k, v in methods.items()}
    return methods, scores


def write_results(result, outdir, *, steps=False, compare=False, truth=None,
                  include_border=False, parameters=None):
    """Write the files of one recognised image into ``outdir``.

    Parameters
    ----------
    result : ImageLoops
    outdir : path
        ``OUT/<stem>``.
    steps : bool
        Also write ``step_I.png`` .. ``step_VI.png``.
    compare : bool
        Also write ``compare.png`` (and ``compare.json``): FAST, Harris, SUSAN and Q-Y.
    truth : dict, optional
        ``{"loops": Loops, "world_to_pixel": callable, "px_per_m": float,
        "corners": (T, 2) pixels}``: adds ``evaluation.json`` and ``evaluation.csv``.
    include_border : bool
    parameters : dict
        Recorded in the provenance.

    Returns
    -------
    dict
        The summary (with ``evaluation`` when truth was given).
    """
    outdir = Path(outdir)
    summary = summarize(result, include_border=include_border)
    files = {}
    table = [(name, col) for name, col in result.columns.items() if name != "label"]
    index, palette = overlay_image(result, indexed=True)
    if "colour" in result.params or summary["n_loops"] == 0:
        # which lines were used is not obvious here: show them beside the loops
        index = _with_mask(index, palette, result.line)
    files["overlay.png"] = _png_bytes(index, palette)
    if steps:
        for k, img in step_images(result).items():
            files[f"step_{k}.png"] = _png_bytes(img)
    evaluation = per_loop = None
    if truth is not None:
        from .evaluate import compare_counts, evaluate

        if truth.get("world_to_pixel") is not None:
            evaluation, per_loop = evaluate(result, truth["loops"], truth["world_to_pixel"],
                                            truth["px_per_m"],
                                            include_border=include_border)
        else:
            evaluation = {}
        if "mapping" in truth:
            evaluation["mapping"] = truth["mapping"]
            evaluation["counts"] = compare_counts(result, truth["loops"],
                                                  include_border=include_border)
        summary["evaluation"] = evaluation
    if compare:
        methods, scores = compare_corners(result, None if truth is None else
                                          truth.get("corners"))
        files["compare.png"] = _compare_figure(result, methods, scores)
        cmp = {"n_corners": {k: int(len(v)) for k, v in methods.items()}, "scores": scores}
        summary["compare"] = cmp
    summary["provenance"] = provenance(**(parameters or {}), **result.params)
    outdir.mkdir(parents=True, exist_ok=True)
    write_columns(outdir / "loops.csv", table)
    for name, data in files.items():
        write_bytes(outdir / name, data)
    if per_loop is not None:
        write_csv(outdir / "evaluation.csv", per_loop)
    write_json(outdir / "summary.json", summary)
    return summary


def _written_by_us(path):
    """Whether ``path`` lies in a result folder of this module (``OUT/<stem>/``)."""
    folder = Path(path).parent
    summary = folder / "summary.json"
    if not (summary.is_file() and (folder / "loops.csv").is_file()):
        return False
    try:
        return "provenance" in json.loads(summary.read_text())
    except (OSError, ValueError):
        return False


def expand_inputs(items):
    """Files named by ``items``, with glob patterns expanded (sorted, duplicates once).

    Files that this module wrote (the overlays and step images in an ``OUT/<stem>/``
    folder, which a pattern such as ``'D/**/*.png'`` matches on a second run into ``D``)
    are not inputs: a pattern skips them; naming one explicitly is refused.

    Parameters
    ----------
    items : iterable of str or os.PathLike
        File names and glob patterns (``**`` recursive).

    Returns
    -------
    paths : list of Path
    missing : list of str
        Patterns or names that match no file, or name one of our own outputs.
    """
    paths, missing, seen = [], [], set()
    for it in items:
        s = str(it)
        if Path(s).exists():
            found = [s]
            if _written_by_us(s):
                missing.append(f"{s}: is an output of 'mesoloop image', not an input image")
                continue
        elif any(ch in s for ch in "*?["):
            found = [f for f in sorted(glob.glob(s, recursive=True)) if not _written_by_us(f)]
        else:
            found = []
        if not found:
            missing.append(f"{s}: no such file")
        for f in found:
            key = str(Path(f).resolve())
            if key not in seen:
                seen.add(key)
                paths.append(Path(f))
    return paths, missing


def _stems(paths):
    stems = [p.stem for p in paths]
    dup = {s for s in stems if stems.count(s) > 1}
    out = []
    for p, s in zip(paths, stems):
        out.append(p.name.replace(".", "_") if s in dup else s)
    # still equal (same name in two folders): number them
    count = {}
    final = []
    for s in out:
        count[s] = count.get(s, 0) + 1
        final.append(s if out.count(s) == 1 else f"{s}-{count[s]}")
    return final


def _image_task(path, stem, out, truth, steps, compare, include_border, options):
    """Recognise one image and write its files (a worker's task): (row, summary, error)."""
    from .recognize import recognize

    path = Path(path)
    try:
        result = recognize(path, **options)
        tr = truth(path, result) if truth is not None else None
        s = write_results(result, Path(out) / stem, steps=steps, compare=compare, truth=tr,
                          include_border=include_border, parameters={"image": str(path)})
    except InputError as exc:
        return None, str(exc) if exc.source else f"{path}: {exc}"
    row = {"image": str(path), "stem": stem, "method": "image",
           "sides_definition": s["sides_definition"], "n_loops": s["n_loops"],
           "n_small": s["n_small"], "n_border": s["n_border"]}
    row.update(index_columns(s))
    if "evaluation" in s:
        ev = s["evaluation"]
        if "junction_accuracy" in ev:
            row["junction_accuracy"] = ev["junction_accuracy"]
            row["sides_accuracy"] = ev["sides_accuracy"]
        if "counts" in ev:
            row["n_true_loops"] = ev["counts"]["exact"]["n"]
            row["counts_equal"] = ev["counts"]["equal"]
    # for the command line's summary line, not for indexes.csv
    row["_lines"] = result.lines_used
    row["_fallback"] = "lines_fallback" in result.params
    return row, None


def _row_columns(rows):
    """The rows (dicts) of the indexes table as columns for :func:`write_columns`: the keys
    in the order first seen, a value missing from a row NaN (as pandas would fill it)."""
    names = list(dict.fromkeys(k for r in rows for k in r))
    cols = []
    for name in names:
        values = [r.get(name, np.nan) for r in rows]
        if any(isinstance(v, str) for v in values):
            values = ["" if not isinstance(v, str) else v for v in values]
        cols.append((name, np.array(values)))
    return cols


def process_images(items, out, *, truth=None, steps=False, compare=False,
                   include_border=False, progress=True, echo=None, jobs=1, dask=None,
                   as_frame=True, claim=None, **options):
    """Recognise many images and write their files plus ``OUT/indexes.csv``.

    A bad image (not an image, truncated, uniform, too small, too large) is reported as
    one line naming the file and skipped; nothing is written for it and the others go on.
    Interrupted (Ctrl-C, SIGTERM), it still writes the table of the images done before
    passing the interruption on.

    Parameters
    ----------
    items : sequence of str or Path
        Image files or glob patterns.
    out : path
        Output folder.
    truth : callable, optional
        ``truth(path, result) -> dict`` for :func:`write_results` (or None for an image);
        with ``jobs`` > 1 or ``dask`` it must be picklable (a module-level function or a
        ``functools.partial`` of one).
    steps, compare, include_border : bool
    progress : bool
        Show a progress bar on stderr.
    echo : callable, optional
        Receives each error line (default: written to stderr above the progress bar).
    jobs : int
        Processes on this machine.
    dask : str or distributed.Client, optional
        Send the images to this ``dask.distributed`` scheduler instead.
    as_frame : bool
        Return the indexes table as a pandas DataFrame (the default), or as a list of one
        dict per image (what the command line asks for: it then never imports pandas,
        about a tenth of its time on one large image).
    claim : callable, optional
        Called with every file name (relative to ``out``) that the images may write,
        before the first image (the command line's
        :meth:`mesoloop.rundir.OutputFolder.claim`, which refuses a user's file).
    **options
        Passed to :func:`mesoloop.image.recognize`.

    Returns
    -------
    rows : pandas.DataFrame or list of dict
        The indexes table (one row per image processed, in the order of the inputs); the
        dicts also hold ``_lines`` (what the lines were taken as) and ``_fallback``
        (whether ``"auto"`` colour selection replaced the default).
    failures : list of str
        One line per failed input.
    """
    from .._parallel import map_tasks
    from .._progress import progress_bar, progress_write

    if echo is None:
        def echo(line):
            progress_write(line)
    paths, missing = expand_inputs(items)
    failures = []
    for line in missing:
        failures.append(line)
        echo(f"mesoloop: error: {line}")
    out = Path(out)
    stems = _stems(paths)
    if claim is not None:
        each = ["loops.csv", "summary.json", "overlay.png"]
        each += [f"step_{k}.png" for k in ("I", "II", "III", "IV", "V", "VI")] if steps else []
        each += ["compare.png"] if compare else []
        each += ["evaluation.csv"] if truth is not None else []
        claim([INDEXES, INDEXES_META] + [f"{s}/{name}" for s in stems for name in each])
    done = {}
    bar = progress_bar(total=len(paths), desc="images", unit="img", enabled=progress)

    def collect(k, result):
        row, error = result
        if error is None:
            done[k] = row
        else:
            failures.append(error)
            echo(f"mesoloop: error: {error}")
        bar.update(1)

    tasks = [(str(p), stem, str(out), truth, steps, compare, include_border, options)
             for p, stem in zip(paths, stems)]
    try:
        map_tasks(_image_task, tasks, collect, jobs=jobs, dask=dask, first_here=True)
    finally:
        bar.close()
        # also on an interruption: the table of the images done so far
        rows = [done[k] for k in sorted(done)]
        table = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
        if table:
            write_columns(out / INDEXES, _row_columns(table), durable=True)
            write_json(out / INDEXES_META, {"images": len(rows), "failed": failures,
                                              "complete": len(rows) + len(failures)
                                              == len(paths) + len(missing),
                                              "provenance": provenance(**_jsonable(options))})
    if as_frame:
        import pandas as pd

        return pd.DataFrame(table), failures
    return rows, failures


def _jsonable(d):
    return json.loads(json.dumps(d, default=str))
