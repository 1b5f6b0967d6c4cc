"""Accuracy on images rendered from random planar networks with known loops."""

import numpy as np
import pytest

from mesoloop.image import recognize
from mesoloop.image.evaluate import evaluate
from mesoloop.testing import degrade, synthetic_network
from mesoloop.network import find_loops, render_network

WIDTHS = [1.5, 3.0, 6.0]


def _case(seed, width, antialias, size=16):
    net = synthetic_network(size, size, merge=0.5, bends=0.5, seed=seed)
    scale = max(20.0, 7.0 * width)  # loops must stay open between thick lines
    rend = render_network(net, px_per_m=scale, line_width=width, antialias=antialias)
    return net, find_loops(net), rend, scale


def _score(variant, seed, width, antialias, bends=False):
    net, loops, rend, scale = _case(seed, width, antialias)
    img = degrade(rend.image, variant, seed)
    res = recognize(img, bends=bends, px_per_m=scale)
    s, _ = evaluate(res, loops, rend.world_to_pixel, scale)
    assert s["n_missed"] == 0 and s["n_merged"] == 0 and s["n_split"] == 0
    return s


@pytest.mark.parametrize("antialias", [True, False])
@pytest.mark.parametrize("width", WIDTHS)
def test_junction_count_plain(width, antialias):
    s = _score("plain", 11, width, antialias)
    assert s["junction_accuracy"] >= 0.99
    assert s["area_error_median"] < 0.03


@pytest.mark.parametrize("variant", ["colour", "inverted"])
@pytest.mark.parametrize("width", [1.5, 4.0])
def test_junction_count_colour_inverted(variant, width):
    s = _score(variant, 12, width, True)
    assert s["junction_accuracy"] >= 0.99


@pytest.mark.parametrize("width", [2.0, 4.0])
def test_junction_count_jpeg_noise(width):
    s = _score("jpeg_noise", 13, width, True)
    assert s["junction_accuracy"] >= 0.97


@pytest.mark.parametrize("width", [2.0, 5.0])
def test_bend_mode_counts_particles(width):
    s = _score("plain", 14, width, True, bends=True)
    assert s["sides_definition"] == "particles"
    assert s["sides_accuracy"] >= 0.97


@pytest.mark.parametrize("variant", ["plain", "inverted"])
def test_one_pixel_lines_without_antialiasing(variant):
    # 1 px lines drawn without antialiasing are only 8-connected on diagonals: the
    # polarity test must not take their 4-connected pieces for loops
    s = _score(variant, 15, 1.0, False)
    assert s["junction_accuracy"] >= 0.99


def test_flatten_background_rescues_uneven_illumination():
    net, loops, rend, scale = _case(16, 2.0, True)
    h, w = rend.image.shape
    light = 0.4 + 0.6 * np.linspace(0, 1, w)[None, :]  # a photograph lit from one side
    img = np.round(rend.image * light).astype(np.uint8)
    plain, _ = evaluate(recognize(img, px_per_m=scale), loops, rend.world_to_pixel, scale)
    assert plain["n_merged"] + plain["n_missed"] > 10  # global Otsu loses the dark side
    res = recognize(img, px_per_m=scale, flatten=17)
    s, _ = evaluate(res, loops, rend.world_to_pixel, scale)
    assert s["n_merged"] == 0 and s["n_missed"] == 0
    assert s["junction_accuracy"] >= 0.99
