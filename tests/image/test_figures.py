"""Loops from figures drawn by other programs: lines picked out by colour.

The real PeGS2 overlays are read from ``../shared/data/realdata/`` (skipped when absent);
the force-chain figure is drawn here by matplotlib, over disks filled in another colour
map, with axes and a colour bar.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mesoloop import InputError
from mesoloop.cli import main
from mesoloop.image import recognize
from mesoloop.image.colour import (bridge_gaps, choose_colour, colour_strength, network_score,
                                   parse_lines, skeleton_branches)
from mesoloop.image.evaluate import compare_counts, evaluate, fit_similarity, true_corners
from mesoloop.network import find_loops
from mesoloop.network.formats import read_frame
from mesoloop.testing import synthetic_network

from ._draw import draw_lines

PEGS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "realdata" / \
    "pegs2-step09-xd1729"


def _force_figure(net, seed=0, dpi=120):
    """The network as a force-chain plot: disks filled by a pale colour map, contact lines
    coloured (and thickened) by force in 'plasma', axes, ticks and a colour bar."""
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    rng = np.random.default_rng(seed)
    force = rng.uniform(0.0, 1.0, len(net.contacts))
    fig = Figure(figsize=(6.4, 5.4), dpi=dpi)
    ax = fig.add_subplot(1, 1, 1)
    disks = PatchCollection([Circle(p, r) for p, r in zip(net.positions, net.radii)],
                            cmap="Blues", edgecolor="none")
    disks.set_array(rng.uniform(0.0, 1.0, net.n_particles))
    disks.set_clim(-0.2, 3.0)  # the pale end of Blues
    ax.add_collection(disks)
    seg = net.positions[net.contacts]
    lines = LineCollection(seg, cmap="plasma", linewidths=1.2 + 2.5 * force)
    lines.set_array(force)
    ax.add_collection(lines)
    fig.colorbar(lines, ax=ax, label="force (N)")
    ax.set_xlim(net.positions[:, 0].min() - 1, net.positions[:, 0].max() + 1)
    ax.set_ylim(net.positions[:, 1].min() - 1, net.positions[:, 1].max() + 1)
    ax.set_aspect("equal")
    ax.set_title("contact forces")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _exact_match(res, net):
    """Counts by junction sides equal, and every exact loop matched one-to-one with its
    junction count, through a similarity fitted from the junctions."""
    loops = find_loops(net)
    counts = compare_counts(res, loops)
    fit = fit_similarity(res.corners, true_corners(net))
    assert fit["ok"], fit
    ev, _ = evaluate(res, loops, fit["to_pixel"], fit["scale"])
    return counts, fit, ev


def test_force_chain_figure_by_colormap():
    net = synthetic_network(7, 8, seed=3)
    img = _force_figure(net)
    res = recognize(img, colour="colormap")
    counts, fit, ev = _exact_match(res, net)
    assert counts["equal"], counts
    assert counts["image"]["n"] == len(find_loops(net).sides) > 20
    assert ev["n_matched"] == ev["n_true"] and ev["n_split"] == 0
    assert ev["junction_accuracy"] == 1.0
    # 'auto' chooses the colour map (every hue of it together), with the same loops
    auto = recognize(img, colour="auto")
    assert auto.lines_used == "colormap (auto)"
    assert np.array_equal(auto.line, res.line)


def test_named_colour_leaves_other_marks_out():
    # red network, a blue one drawn across it, black axes and a green label bar: only
    # the red lines count
    pts = [(20, 20), (120, 20), (220, 20), (20, 120), (120, 120), (220, 120), (20, 220),
           (120, 220), (220, 220)]
    edges = [(0, 1), (1, 2), (3, 4), (4, 5), (6, 7), (7, 8), (0, 3), (3, 6), (1, 4), (4, 7),
             (2, 5), (5, 8), (0, 4)]
    red = draw_lines(pts, edges, (240, 240), 3) == 0
    blue = draw_lines([(60, 5), (60, 235), (5, 170), (235, 170)], [(0, 1), (2, 3)],
                      (240, 240), 5) == 0
    img = np.full((240, 240, 3), 255, np.uint8)
    img[red] = (230, 20, 20)
    img[blue] = (20, 40, 230)  # drawn over the red lines: cuts them
    img[0:2, :] = 0
    img[:, 0:2] = 0
    img[100:106, 140:200] = (20, 200, 20)
    res = recognize(img, colour="red")
    t = res.columns
    from mesoloop.network import ContactNetwork

    exact = find_loops(ContactNetwork(np.array(pts, float) * [1, -1], np.full(9, 10.0),
                                      np.array(edges)))
    assert sorted(t["junction_sides"][~t["border"]].tolist()) == \
        sorted(exact.junction_sides.tolist()) == [3, 3, 3, 3, 3]
    assert res.lines_used == "red"
    assert res.params["colour_lines"]["bridges"] >= 4
    # '#e61414' and a hue tolerance name the same lines
    same = recognize(img, colour="#e61414", tolerance=20)
    assert np.array_equal(same.line, res.line)
    blue_only = recognize(img, colour="blue")
    assert not ((blue_only.columns["sides"] >= 3) & ~blue_only.columns["border"]).any()


def test_parse_lines_and_errors():
    assert parse_lines("black") == ("dark",)
    assert parse_lines("white") == ("light",)
    assert parse_lines("auto") == ("auto",)
    kind, hue, name = parse_lines("#00ff00")
    assert kind == "hue" and abs(hue - 120) < 1e-6
    import colorsys

    ref = 360 * colorsys.rgb_to_hsv(0x1f / 255, 0x77 / 255, 0xb4 / 255)[0]  # tab:blue
    assert abs(parse_lines("tab:blue")[1] - ref) < 1e-4
    for bad in ("#12345", "nocolour", "grey"):
        with pytest.raises(InputError):
            parse_lines(bad)
    with pytest.raises(InputError, match="grey image"):
        recognize(np.full((40, 40), 200, np.uint8), colour="red")
    with pytest.raises(InputError, match="no pixel has the line colour"):
        recognize(np.full((40, 40, 3), 200, np.uint8) + np.eye(40, dtype=np.uint8)[..., None],
                  colour="red")


def test_strength_and_score_against_hand_counts():
    rgb = np.zeros((3, 4, 3), np.uint8)
    rgb[0, 0] = (200, 50, 50)    # red, chroma 150
    rgb[0, 1] = (50, 200, 50)    # green
    rgb[0, 2] = (128, 128, 128)  # grey
    rgb[1, 0] = (100, 0, 40)     # dark red-magenta, hue 336
    s = colour_strength(rgb, 0.0, 30.0)
    assert s[0, 0] == 150 and s[0, 1] == 0 and s[0, 2] == 0 and s[1, 0] == 100
    assert colour_strength(rgb, None)[0, 1] == 150
    # a straight line scores its length; a circle (curved) scores below zero
    yy, xx = np.mgrid[0:200, 0:200]
    line = (np.abs(yy - 100) <= 2) & (xx >= 20) & (xx < 180)
    ring = np.abs(np.hypot(yy - 100, xx - 100) - 70) <= 2.5
    _, br, _, w = skeleton_branches(line)
    assert 150 <= network_score(br, w) <= 162
    _, br, _, w = skeleton_branches(ring | (line & (xx < 40)))
    assert network_score(br, w) < 0


def test_bridge_gaps_joins_collinear_pieces_only():
    yy, xx = np.mgrid[0:60, 0:200]
    line = (np.abs(yy - 30) <= 2) & (((xx >= 10) & (xx < 90)) | ((xx >= 104) & (xx < 190)))
    # a piece pointing elsewhere, beyond the gap allowed
    line |= (np.abs(xx - 100) <= 2) & (yy < 8)
    before = line.copy()
    br = bridge_gaps(line, max_gap=20)
    assert len(br) == 2 and line[30, 90:104].all()
    assert np.array_equal(line[:8], before[:8])
    line = before.copy()
    assert bridge_gaps(line, max_gap=8) == [] and np.array_equal(line, before)


def test_summary_line_never_nan(tmp_path):
    img = np.full((60, 80), 255, np.uint8)
    img[30, :] = 0  # one line: no loop at all
    from PIL import Image

    Image.fromarray(img).save(tmp_path / "flat.png")
    r = CliRunner().invoke(main, ["image", str(tmp_path / "flat.png"), "-o",
                                  str(tmp_path / "o"), "--no-progress"])
    assert r.exit_code == 0, r.output
    assert "nan%" not in r.output
    assert "flat: no loops found" in r.output and "--lines" in r.output
    assert "--invert" in r.output
    # the overlay shows the line mask beside the loops
    from PIL import Image as I

    ov = np.asarray(I.open(tmp_path / "o" / "flat" / "overlay.png").convert("RGB"))
    assert ov.shape[1] == 2 * 80 + 8
    assert (ov[30, :80] == 0).all() and (ov[:29, :80] == 255).all()


@pytest.mark.skipif(not PEGS.is_dir(), reason="../shared/data/realdata is absent")
def test_pegs2_overlays_against_their_contact_data(tmp_path):
    """All four contactDetect overlays: loops by junction sides equal to the exact loops
    of the same frame's contact data (walls left out), per frame and per loop."""
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["image", str(PEGS / "Contacts_Step09-000*.jpg"), "-o",
                                  str(out), "--truth",
                                  str(PEGS / "Step09-000*_contacts.mat"), "--truth-format",
                                  "pegs", "--no-progress"])
    assert r.exit_code == 0, r.output
    assert r.output.count("lines: red (auto)") == 4 and "nan%" not in r.output
    exact = {1: (24, [2, 14, 7, 1, 0]), 2: (25, [2, 16, 6, 1, 0]),
             3: (26, [2, 18, 5, 1, 0]), 4: (25, [2, 16, 6, 1, 0])}
    for k in range(1, 5):
        net = read_frame("pegs", [PEGS / f"Step09-000{k}_contacts.mat"])
        loops = find_loops(net)
        js = np.minimum(loops.junction_sides, 6)
        # the counts written here, checked against the exact loops themselves
        assert (len(js), np.bincount(js, minlength=7)[2:].tolist()) == exact[k]
        s = json.loads((out / f"Contacts_Step09-000{k}" / "summary.json").read_text())
        ev = s["evaluation"]
        assert ev["counts"]["equal"], ev["counts"]
        assert ev["counts"]["image"]["n"] == exact[k][0]
        assert ev["mapping"]["ok"] and ev["mapping"]["reflected"]
        assert ev["n_matched"] == ev["n_true"] == exact[k][0]
        assert ev["junction_accuracy"] == 1.0


@pytest.mark.skipif(not PEGS.is_dir(), reason="../shared/data/realdata is absent")
def test_pegs_contacts_mat_reader():
    net = read_frame("pegs", [PEGS / "Step09-0001_contacts.mat"])
    assert net.n_particles == 29 and len(net.contacts) == 52
    assert net.n_wall_contacts == 12
    from scipy.io import loadmat

    m = loadmat(PEGS / "Step09-0001_contacts.mat", squeeze_me=True, struct_as_record=False)
    z = sum(int(p.z) for p in m["particle"])
    assert 2 * len(net.contacts) + net.n_wall_contacts == z == 116
    # y is minus the image row, as the pegs tables are read
    p0 = m["particle"][0]
    assert np.allclose(net.positions[0], (p0.x, -p0.y))


if __name__ == "__main__":  # the figure, to look at
    from PIL import Image

    Image.fromarray(_force_figure(synthetic_network(7, 8, seed=3))).save("force_figure.png")


def test_crop_leaves_the_frame_out():
    from ._draw import grid

    _, _, net = grid(4, 24, 12, 2)
    h, w = net.shape
    fig = np.full((h + 80, w + 120), 255, np.uint8)
    fig[40:40 + h, 60:60 + w] = net
    # a figure's frame and a tick label outside the network's box
    fig[5:8, :] = 0
    fig[-8:-5, :] = 0
    fig[:, 5:8] = 0
    fig[:, -8:-5] = 0
    fig[20:30, 20:24] = 0
    box = (60, 40, 60 + w, 40 + h)
    res = recognize(fig, crop=box)
    ref = recognize(net)
    assert res.n_loops == ref.n_loops == 16
    assert np.array_equal(np.sort(res.columns["junction_sides"]),
                          np.sort(ref.columns["junction_sides"]))
    with pytest.raises(InputError, match="crop box"):
        recognize(fig, crop=(0, 0, w + 500, 10))
    r = CliRunner().invoke(main, ["image", "x.png", "-o", "o", "--crop", "1,2,3"])
    assert r.exit_code == 2 and "--crop" in r.output


def test_truth_format_errors(tmp_path):
    from PIL import Image

    Image.fromarray(np.full((20, 20), 255, np.uint8)).save(tmp_path / "a.png")
    for args, words in ((["--truth-format", "pegs"], "--truth-format"),
                        (["--truth", str(tmp_path / "a.png"), "--truth-format", "nope"],
                         "unknown format"),
                        (["--truth", str(tmp_path / "missing.npz")], "no such file"),
                        (["--lines", "#12"], "#rrggbb")):
        r = CliRunner().invoke(main, ["image", str(tmp_path / "a.png"), "-o",
                                      str(tmp_path / "o"), *args])
        assert r.exit_code == 2 and words in r.output, r.output
        assert not (tmp_path / "o").exists()
