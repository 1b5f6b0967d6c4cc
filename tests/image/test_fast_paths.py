"""The default path's own kernels against the library code they replace.

Connected components, the erosion of the polarity test, the corner merge and the overlay
are our own code so that a default run needs neither scipy's ndimage, spatial and sparse
modules nor an RGB copy of the image; each is checked here against an independent
reference (scipy, or the plain numpy drawing) on random and hand-built inputs.
"""

import io
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from mesoloop.image import _kernels, as_contact_image, detect_polarity, label_domains, recognize
from mesoloop.image.corners import merge_corners
from mesoloop.image.output import _png_bytes, overlay_image, write_results
from mesoloop.image.segment import components

from ._draw import draw_lines, grid


def _random_masks(seed, count):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        h, w = (int(v) for v in rng.integers(1, 70, 2))
        yield rng.random((h, w)) < rng.uniform(0.1, 0.9)


@pytest.mark.parametrize("conn8", [False, True])
@pytest.mark.parametrize("value", [True, False])
def test_components_are_scipy_labels(value, conn8):
    masks = list(_random_masks(3, 150))
    masks += [np.zeros((5, 7), bool), np.ones((6, 4), bool), grid(3, 20, 6, 2)[2] == 0,
              np.eye(9, dtype=bool), np.eye(9, dtype=bool)[::-1]]
    structure = np.ones((3, 3)) if conn8 else None
    for m in masks:
        ref, n_ref = ndimage.label(m == value, structure=structure)
        labels, n, sizes = components(m, value, conn8=conn8)
        assert n == n_ref
        assert labels.dtype == np.int32 and np.array_equal(labels, ref)
        counts = np.bincount(ref.ravel(), minlength=n + 1)
        counts[0] = 0
        assert np.array_equal(sizes[: n + 1], counts) and not sizes[n + 1:].any()


def test_erosion_is_scipy_erosion():
    for m in _random_masks(4, 100):
        for value in (True, False):
            out = np.empty_like(m)
            _kernels.erode4(m, value, out)
            assert np.array_equal(out, ndimage.binary_erosion(m == value, border_value=1))


def _label_domains_reference(line, min_area):
    labels, n = ndimage.label(~line)
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    keep = sizes >= min_area
    keep[0] = False
    lut = np.zeros(n + 1, np.int32)
    lut[keep] = np.arange(1, keep.sum() + 1)
    out_line = line | (~keep[labels] & (labels > 0))
    return lut[labels], int(keep.sum()), out_line


@pytest.mark.parametrize("min_area", [1, 8, 30])
def test_label_domains_against_scipy(min_area):
    for m in list(_random_masks(5, 60)) + [grid(4, 22, 12, 2)[2] == 0]:
        ref, n_ref, line_ref = _label_domains_reference(m, min_area)
        line = m.copy()
        labels, n = label_domains(line, min_area=min_area)
        assert n == n_ref and np.array_equal(labels, ref) and np.array_equal(line, line_ref)


def _blocks(luma, k, reduce):
    # k x k blocks by padding with the block's own edge values and reshaping
    h, w = luma.shape
    H, W = -(-h // k) * k, -(-w // k) * k
    p = np.pad(luma, ((0, H - h), (0, W - w)), mode="edge")
    return reduce(reduce(p.reshape(H // k, k, W // k, k), axis=3), axis=1)


def _polarity_reference(luma, maxval, min_area=8, target=1024 * 1024):
    # the topological test written with scipy.ndimage (as the module once did), on the
    # whole image or its block minima / maxima
    from mesoloop.image.segment import otsu_threshold

    h, w = luma.shape
    t = otsu_threshold(luma, nbins=maxval + 1)
    k = 1
    while -(-h // k) * -(-w // k) > target:
        k += 1
    low = _blocks(luma, k, np.min) if k > 1 else luma
    high = _blocks(luma, k, np.max) if k > 1 else luma

    def count(lab, n):
        return int((np.bincount(lab.ravel())[1:] >= min_area).sum()) if n else 0

    def lines(mask):
        return count(*ndimage.label(mask, structure=np.ones((3, 3))))

    def loops(mask):
        return count(*ndimage.label(ndimage.binary_erosion(mask, border_value=1)))

    lo, hi = low > t, high > t
    return not (loops(~hi) / max(lines(hi), 1) > loops(lo) / max(lines(~lo), 1))


def test_polarity_against_scipy_reference():
    rng = np.random.default_rng(6)
    images = [grid(4, 22, 12, 2)[2], grid(4, 14, 10, 7)[2], grid(5, 16, 8, 1)[2]]
    pts = rng.uniform(5, 115, (30, 2))
    images.append(draw_lines(pts, [(i, (i * 7 + 3) % 30) for i in range(30)], (120, 120), 1))
    images += [(rng.random((60, 80)) * 255).astype(np.uint8) for _ in range(5)]
    images.append(np.tile(np.uint8([0, 255]), (40, 20)))
    for img in images:
        for x in (img, 255 - img):
            assert detect_polarity(x, 255) == _polarity_reference(x, 255)
    big = grid(3, 30, 500, 3)[2]  # judged through blocks of 3 x 3 pixels
    for x in (big, 255 - big):
        assert detect_polarity(x, 255, target=200 * 200) == \
            _polarity_reference(x, 255, target=200 * 200)
        assert detect_polarity(x, 255, target=200 * 200) == (x is big)


def test_polarity_of_a_large_image_judged_whole():
    # a network in one corner of a large white image: the central 1024 x 1024 pixels are
    # all white (once refused as uniform, or read with the wrong polarity)
    _, _, net = grid(5, 24, 10, 2)
    canvas = np.full((1400, 1500), 255, np.uint8)
    canvas[20:20 + net.shape[0], 30:30 + net.shape[1]] = net
    assert (canvas[188:1212, 238:1262] == 255).all()
    for x, dark in ((canvas, True), (255 - canvas, False)):
        assert detect_polarity(x, 255) is dark
        ci = as_contact_image(x)
        assert ci.inverted is not dark
    res = recognize(canvas)
    ref = recognize(net)
    assert res.n_loops == ref.n_loops == 25
    assert np.array_equal(np.sort(res.columns["junction_sides"]),
                          np.sort(ref.columns["junction_sides"]))


def _merge_reference(ids, centroids, radius):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(centroids)
    if n < 2 or radius <= 0:
        return ids, n
    cand = cKDTree(centroids).query_pairs(float(radius), output_type="ndarray")
    if len(cand) == 0:
        return ids, n
    g = coo_matrix((np.ones(len(cand)), (cand[:, 0], cand[:, 1])), shape=(n, n))
    nc, comp = connected_components(g, directed=False)
    return comp[ids].astype(np.int32), int(nc)


def test_merge_corners_against_scipy():
    rng = np.random.default_rng(7)
    for k in range(300):
        n = int(rng.integers(0, 200))
        pts = rng.uniform(0, rng.uniform(1, 150), (n, 2))
        if k % 3 == 0:
            pts = np.round(pts)  # lattice points: pairs exactly at the radius (<= merges)
        ids = rng.integers(0, max(n, 1), 40).astype(np.int32) if n else np.zeros(0, np.int32)
        radius = float(rng.choice([0.0, 1.0, 2.0, 5.0, rng.uniform(0.1, 30.0)]))
        got, n_got = merge_corners(ids, pts, radius)
        ref, n_ref = _merge_reference(ids, pts, radius)
        assert n_got == n_ref and got.dtype == ref.dtype and np.array_equal(got, ref)
    # a radius far below the extent (cells capped at a millionth of it)
    pts = np.array([[0.0, 0.0], [1e5, 1e5], [1e5, 1e5 + 1e-9], [3.0, 1e5]])
    ids = np.arange(4, dtype=np.int32)
    got, n_got = merge_corners(ids, pts, 1e-7)
    ref, n_ref = _merge_reference(ids, pts, 1e-7)
    assert n_got == n_ref == 3 and np.array_equal(got, ref)


def _overlay_reference(result):
    # the overlay drawn directly in RGB: colour per label, lines darkened, squares
    from mesoloop.image.output import _BORDER, _OUTER, TYPE_COLOURS

    t = result.table
    lut = np.zeros((int(result.labels.max()) + 1, 3), np.uint8)
    for typ, col in TYPE_COLOURS.items():
        lut[t["label"].to_numpy()[t["type"].to_numpy() == typ]] = col
    lut[t["label"].to_numpy()[t["border"].to_numpy()]] = _BORDER
    lut[result.outer] = _OUTER
    rgb = lut[result.labels]
    rgb[result.line] = (rgb[result.line] * 0.35).astype(np.uint8)
    h, w = rgb.shape[:2]

    def dots(xy, colour, r):
        for x, y in np.round(np.asarray(xy).reshape(-1, 2)).astype(int):
            rgb[max(0, y - r):min(h, y + r + 1), max(0, x - r):min(w, x + r + 1)] = colour

    dots(result.corners, (0, 0, 0), 2)
    dots(result.corners, (255, 255, 255), 0)
    if len(result.bends):
        dots(result.bends, (200, 0, 200), 2)
    return rgb


def _results():
    from mesoloop.network import render_network
    from mesoloop.testing import synthetic_network

    net = synthetic_network(9, 9, merge=0.4, bends=0.6, seed=3)
    img = render_network(net, px_per_m=22, line_width=2.5).image
    yield recognize(img, bends=True)  # bends (magenta), and loops cut by the border:
    yield recognize(img[7:-20, 15:-9])
    yield recognize(grid(4, 22, 12, 2)[2][:, 6:])  # corners on the image's edge


def test_overlay_pixels_and_indexed_png(tmp_path):
    for res in _results():
        ref = _overlay_reference(res)
        rgb = overlay_image(res)
        assert rgb.dtype == np.uint8 and np.array_equal(rgb, ref)
        index, palette = overlay_image(res, indexed=True)
        assert index.shape == res.labels.shape and len(palette) <= 256
        assert np.array_equal(palette[index], ref)
        data = _png_bytes(index, palette)
        Image.open(io.BytesIO(data)).verify()  # chunk CRCs and the end of the file
        with Image.open(io.BytesIO(data)) as im:
            assert im.mode == "P" and im.size == (ref.shape[1], ref.shape[0])
            assert np.array_equal(np.asarray(im.convert("RGB")), ref)
        write_results(res, tmp_path / "out")
        with Image.open(tmp_path / "out" / "overlay.png") as im:
            assert np.array_equal(np.asarray(im.convert("RGB")), ref)


def test_default_run_needs_no_heavy_scipy_modules(tmp_path):
    # ndimage, spatial and sparse (and matplotlib) cost more to import than a large
    # image's whole recognition; the default path must not load them
    img = tmp_path / "g.png"
    Image.fromarray(255 - grid(4, 22, 12, 2)[2]).save(img)
    code = (
        "import sys\n"
        "from mesoloop.image import recognize\n"
        "from mesoloop.image.output import write_results\n"
        f"write_results(recognize({str(img)!r}), {str(tmp_path / 'out')!r})\n"
        "heavy = [m for m in ('scipy.ndimage', 'scipy.spatial', 'scipy.sparse',\n"
        "                     'matplotlib') if m in sys.modules]\n"
        "print(heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


def test_the_image_command_imports_neither_pandas_nor_heavy_scipy(tmp_path):
    # pandas alone is about a tenth of a whole 'mesoloop image' on a 16 Mpx image; the
    # command writes its tables without it, also for an image that mesoloop rendered
    # (whose pixel mapping brings in the network package)
    from mesoloop.network import render_network
    from mesoloop.testing import synthetic_network

    plain = tmp_path / "g.png"
    Image.fromarray(255 - grid(4, 22, 12, 2)[2]).save(plain)
    rendered = tmp_path / "net.png"
    render_network(synthetic_network(6, 6, seed=3), px_per_m=20.0).save(rendered)
    code = (
        "import atexit, runpy, sys\n"
        "names = ('pandas', 'scipy.ndimage', 'scipy.spatial', 'scipy.sparse', 'matplotlib')\n"
        "atexit.register(lambda: print('LOADED', [m for m in names if m in sys.modules]))\n"
        f"sys.argv = ['mesoloop', 'image', {str(plain)!r}, {str(rendered)!r}, '-o',\n"
        f"            {str(tmp_path / 'out')!r}, '--no-progress', '--jobs', '1']\n"
        "runpy.run_module('mesoloop', run_name='__main__')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "LOADED []"
    # and what it wrote reads back as the tables pandas would have written
    import pandas as pd

    for stem in ("g", "net"):
        loops = pd.read_csv(tmp_path / "out" / stem / "loops.csv")
        assert list(loops.columns[:3]) == ["loop_id", "sides", "junction_sides"]
        assert loops["loop_id"].tolist() == list(range(1, len(loops) + 1))
    idx = pd.read_csv(tmp_path / "out" / "indexes.csv")
    assert idx["stem"].tolist() == ["g", "net"] and (idx["n_loops"] > 0).all()
    assert np.allclose(idx[["omega_3", "omega_4", "omega_5", "omega_6+"]].sum(axis=1), 1.0)
