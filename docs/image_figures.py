"""The pictures of docs/image.md's section on figures drawn by other programs.

    python docs/image_figures.py   # from the repository root

writes ``docs/image_pegs2.png`` (mesoloop's overlays of the four PeGS2 contactDetect
figures in ``../shared/data/realdata/pegs2-step09-xd1729/``: the line mask selected, and
the loops by type) and ``docs/image_force_figure.png`` (the test's matplotlib force-chain
figure and mesoloop's overlay of it), and prints the table of the section.
"""

import sys
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mesoloop.image import recognize  # noqa: E402
from mesoloop.image.evaluate import (compare_counts, evaluate, fit_similarity,  # noqa: E402
                                     true_corners)
from mesoloop.image.output import _with_mask, overlay_image  # noqa: E402
from mesoloop.network import find_loops  # noqa: E402
from mesoloop.network.formats import read_frame  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "realdata" / "pegs2-step09-xd1729"


def _panel(res, scale):
    index, palette = overlay_image(res, indexed=True)
    img = palette[_with_mask(index, palette, res.line)]
    box = res.params["colour_lines"]["box"]
    if box is not None:  # the network's box, in both halves
        x0, y0, x1, y1 = box
        w = res.labels.shape[1]
        img = np.concatenate([img[y0:y1, x0:x1], img[y0:y1, w + 8 + x0:w + 8 + x1]], axis=1)
    im = Image.fromarray(img)
    return im.resize((int(im.width * scale), int(im.height * scale)), Image.LANCZOS)


def _row(res, net):
    loops = find_loops(net)
    c = compare_counts(res, loops)
    fit = fit_similarity(res.corners, true_corners(net))
    ev, _ = evaluate(res, loops, fit["to_pixel"], fit["scale"])
    img, ex = c["image"]["counts"], c["exact"]["counts"]
    cells = " | ".join(f"{img[k]} / {ex[k]}" for k in ("L<3", "L3", "L4", "L5", "L6+"))
    return (f"{c['image']['n']} / {c['exact']['n']} | {cells} | {ev['n_matched']} of "
            f"{ev['n_true']} | {ev['junction_accuracy']:.3f} | {fit['scale']:.4f}, "
            f"{fit['rms_px']:.2f} px")


def main():
    panels = []
    print("| frame | lines | loops (image / exact) | L<3 | L3 | L4 | L5 | L6+ | matched | "
          "junction accuracy | fit: px per data px, RMS |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for k in range(1, 5):
        res = recognize(DATA / f"Contacts_Step09-000{k}.jpg")
        net = read_frame("pegs", [DATA / f"Step09-000{k}_contacts.mat"])
        print(f"| {k} | {res.lines_used} | {_row(res, net)} |")
        panels.append(_panel(res, 0.22))
    w, h = panels[0].size
    sheet = Image.new("RGB", (2 * w + 10, 2 * h + 10), "white")
    for k, p in enumerate(panels):
        sheet.paste(p, ((k % 2) * (w + 10), (k // 2) * (h + 10)))
    sheet.convert("P", palette=Image.ADAPTIVE, colors=64).save(
        ROOT / "docs" / "image_pegs2.png", optimize=True)

    sys.path.insert(0, str(ROOT / "tests"))
    from image.test_figures import _force_figure

    from mesoloop.testing import synthetic_network

    net = synthetic_network(7, 8, seed=3)
    fig = _force_figure(net)
    res = recognize(fig, colour="colormap")
    print(f"| force figure | {res.lines_used} | {_row(res, net)} |")
    left = Image.fromarray(fig)
    right = Image.fromarray(overlay_image(res))
    sheet = Image.new("RGB", (left.width + right.width + 10, left.height), "white")
    sheet.paste(left, (0, 0))
    sheet.paste(right, (left.width + 10, 0))
    sheet = sheet.resize((sheet.width // 2, sheet.height // 2), Image.LANCZOS)
    sheet.convert("P", palette=Image.ADAPTIVE, colors=64).save(
        ROOT / "docs" / "image_force_figure.png", optimize=True)


if __name__ == "__main__":
    main()
