import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from PIL import Image

from mesoloop.cli import main

from ._draw import grid
from .test_read import bomb_png


def test_many_images_with_bad_ones(tmp_path):
    img = grid(4, 22, 12, 2)[2]
    good = tmp_path / "good.png"
    Image.fromarray(img).save(good)
    Image.fromarray(255 - img).save(tmp_path / "inv.png")
    (tmp_path / "bad.png").write_bytes(b"nope")
    trunc = tmp_path / "trunc.png"
    trunc.write_bytes(good.read_bytes()[:-60])
    Image.fromarray(np.full((30, 30), 255, np.uint8)).save(tmp_path / "white.png")
    Image.fromarray(np.zeros((30, 30), np.uint8)).save(tmp_path / "black.png")
    Image.fromarray(np.zeros((1, 1), np.uint8)).save(tmp_path / "one.png")
    bomb_png(tmp_path / "bomb.png")
    out = tmp_path / "OUT"
    r = CliRunner().invoke(main, ["image", str(tmp_path / "*.png"), "-o", str(out),
                                  "--bends", "--steps", "--no-progress"])
    assert r.exit_code == 2, r.output
    for name in ("bad", "trunc", "white", "black", "one", "bomb"):
        assert f"{name}.png" in r.output
        assert not (out / name).exists()
    for name in ("good", "inv"):
        d = out / name
        t = pd.read_csv(d / "loops.csv")
        assert {"loop_id", "sides", "type", "area_px", "x", "y", "border",
                "junction_sides", "sides_definition"} <= set(t.columns)
        assert sorted(t["sides"]) == [4] * 16
        assert (t["sides_definition"] == "particles").all()
        s = json.loads((d / "summary.json").read_text())
        assert s["n_loops"] == 16 and s["number_fraction"]["L4"] == 1.0
        assert set(s["area_fraction"]) == {"L3", "L4", "L5", "L6+"}
        assert "mesoloop_version" in s["provenance"]
        for k in ("I", "II", "III", "IV", "V", "VI"):
            assert (d / f"step_{k}.png").is_file()
        assert (d / "overlay.png").is_file()
        # x, y is a pixel inside the loop's open interior
        assert (img[t["y"], t["x"]] == 255).all()
    idx = pd.read_csv(out / "indexes.csv")
    assert sorted(idx["stem"]) == ["good", "inv"]
    assert json.loads((out / "inv" / "summary.json").read_text())["inverted"]


def test_truth_and_compare(tmp_path):
    from mesoloop.testing import synthetic_network
    from mesoloop.network import render_network

    net = synthetic_network(8, 8, merge=0.4, bends=0.5, seed=5)
    snap = tmp_path / "net.npz"
    np.savez(snap, position=net.positions, radius=net.radii, contacts=net.contacts)
    render_network(net, px_per_diameter=25, line_width=2).save(tmp_path / "net.png")
    out = tmp_path / "OUT"
    r = CliRunner().invoke(main, ["image", str(tmp_path / "net.png"), "-o", str(out),
                                  "--bends", "--compare", "--truth", str(snap),
                                  "--truth-px-per-diameter", "25", "--no-progress"])
    assert r.exit_code == 0, r.output
    s = json.loads((out / "net" / "summary.json").read_text())
    ev = s["evaluation"]
    assert ev["n_missed"] == 0 and ev["n_merged"] == 0 and ev["n_split"] == 0
    assert ev["junction_accuracy"] >= 0.95 and ev["sides_accuracy"] >= 0.95
    assert set(s["compare"]["scores"]) == {"Q-Y", "FAST", "Harris", "SUSAN"}
    assert s["compare"]["scores"]["Q-Y"]["recall"] >= 0.95
    assert (out / "net" / "compare.png").is_file()


def test_rendered_images_carry_their_pixel_mapping(tmp_path):
    # a rendering written by mesoloop holds its scale and origin (PNG text chunk, TIFF
    # description): areas come out in m^2 and --truth needs no render options, with the
    # same evaluation as when the options are given
    from mesoloop.image import read_image, recognize
    from mesoloop.testing import synthetic_network
    from mesoloop.network import render_network

    net = synthetic_network(6, 6, merge=0.3, bends=0.0, seed=2)
    snap = tmp_path / "net.npz"
    np.savez(snap, position=net.positions, radius=net.radii, contacts=net.contacts)
    rend = render_network(net, px_per_diameter=22, line_width=2)
    for name in ("net.png", "net.tif"):
        rend.save(tmp_path / name)
        ci = read_image(tmp_path / name)
        assert ci.rendering == {"px_per_m": rend.px_per_m, "origin": list(rend.origin),
                                "margin_px": rend.margin}
    plain = tmp_path / "plain.png"
    Image.fromarray(rend.image).save(plain)
    assert read_image(plain).rendering is None

    stored = recognize(tmp_path / "net.png")
    given = recognize(plain, px_per_m=rend.px_per_m)
    assert stored.px_per_m == rend.px_per_m
    assert np.array_equal(stored.table["area"], given.table["area"])
    assert np.isnan(recognize(plain).table["area"]).all()

    runs = {}
    for label, args in (("stored", []), ("given", ["--truth-px-per-diameter", "22"])):
        out = tmp_path / label
        r = CliRunner().invoke(main, ["image", str(tmp_path / "net.png"), "-o", str(out),
                                      "--truth", str(snap), "--no-progress", *args])
        assert r.exit_code == 0, r.output
        runs[label] = json.loads((out / "net" / "summary.json").read_text())["evaluation"]
    assert runs["stored"] == runs["given"]
    assert runs["stored"]["n_missed"] == 0

    # contact data of another network, or of this one moved by 3 px, do not fit the
    # stored mapping
    other = synthetic_network(5, 7, merge=0.3, bends=0.0, seed=9)
    for k, (pos, n) in enumerate([(other.positions * 1.3 + 0.01, other),
                                  (net.positions + [3 / rend.px_per_m, 0.0], net)]):
        snap2 = tmp_path / f"other{k}.npz"
        np.savez(snap2, position=pos, radius=n.radii, contacts=n.contacts)
        r = CliRunner().invoke(main, ["image", str(tmp_path / "net.png"), "-o",
                                      str(tmp_path / f"bad{k}"), "--truth", str(snap2),
                                      "--no-progress"])
        assert r.exit_code == 2
        assert "does not match the pixel mapping" in r.output


def test_a_damaged_pixel_mapping_is_refused(tmp_path):
    from PIL.PngImagePlugin import PngInfo

    from mesoloop.errors import InputError
    from mesoloop.image import read_image
    from mesoloop.network.render import RENDERING_KEY

    img = grid(3, 22, 12, 2)[2]
    size = f"[{img.shape[1]}, {img.shape[0]}]"
    ok = {"px_per_m": "5", "origin": "[0, 0]", "margin_px": "10", "size": size}

    def entry(**changes):
        return "{" + ", ".join(f'"{k}": {v}' for k, v in {**ok, **changes}.items()) + "}"

    path = tmp_path / "m.png"
    info = PngInfo()
    info.add_text(RENDERING_KEY, entry())
    Image.fromarray(img).save(path, pnginfo=info)
    assert read_image(path).rendering == {"px_per_m": 5.0, "origin": [0.0, 0.0],
                                          "margin_px": 10.0}
    # rescaled after rendering (the text kept): the mapping no longer holds, so none
    info = PngInfo()
    info.add_text(RENDERING_KEY, entry(size="[7, 9]"))
    Image.fromarray(img).save(path, pnginfo=info)
    assert read_image(path).rendering is None
    for text in ("{not json", entry(px_per_m="-1"), entry(px_per_m="1e999"),
                 entry(px_per_m=str(10**400)), entry(origin='"12"'), entry(margin_px="-3"),
                 '{"px_per_m": 5}', "[" * 100_000 + "]" * 100_000, "[1, 2]"):
        info = PngInfo()
        info.add_text(RENDERING_KEY, text)
        path = tmp_path / "m.png"
        Image.fromarray(img).save(path, pnginfo=info)
        with pytest.raises(InputError, match=RENDERING_KEY) as info:
            read_image(path)
        assert "m.png" in str(info.value)
