"""Reading contact-network images into one grey channel with the lines bright.

Any PNG, JPEG, TIFF or BMP that Pillow opens is taken: greyscale or colour, 8 or 16 bit,
with or without alpha (flattened onto white). The result is one channel in which the
contact lines are *high* and the loop interiors *low*, whatever the polarity of the file:

* the polarity (dark lines on light, or light lines on dark) is detected from the topology
  of the two Otsu classes (see :func:`detect_polarity`) unless the caller fixes it;
* a colour image is reduced channel-wise so that coloured lines (force-chain plots) keep
  their contrast: for dark-or-coloured lines on a light background the grey is the
  *smallest* channel (a yellow line on white has a dark blue channel), for light lines on
  a dark background the *largest*.
"""

import json
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..config import AnalysisConfig
from ..errors import InputError

__all__ = ["ContactImage", "read_image", "as_contact_image", "detect_polarity",
           "flatten_background", "DEFAULT_MAX_PIXELS"]

#: Images with more pixels than this are refused before decoding (decompression bombs).
DEFAULT_MAX_PIXELS = 200_000_000

_MIN_SIDE = 8


@dataclass(frozen=True)
class ContactImage:
    """One grey channel of a contact-network image, lines bright.

    Attributes
    ----------
    grey : ndarray of uint8 or uint16, shape (H, W)
        Grey values with the contact lines high, in ``[0, maxval]``.
    maxval : int
        255 for 8-bit data, 65535 for 16-bit data.
    inverted : bool
        True when the source had light lines on a dark background.
    source : str
        The file name, or ``"<array>"``.
    rendering : dict or None
        The pixel mapping stored in the file by :meth:`mesoloop.network.Rendering.save`
        (``px_per_m``, ``origin`` (x, y) of pixel ``(margin, margin)``, ``margin_px``), or
        None for any other image.
    colour : str or None
        The line colour the grey was selected by (:mod:`mesoloop.image.colour`: a colour
        name or ``#rrggbb``, ``"colormap"``, with ``" (auto)"`` when ``"auto"`` chose it),
        or None when the lines were taken by their darkness (or lightness).
    """

    grey: np.ndarray
    maxval: int
    inverted: bool
    source: str = "<array>"
    rendering: dict | None = None
    colour: str | None = None

    @property
    def lines_used(self):
        """What the lines were taken as, in words (for the summary)."""
        if self.colour is not None:
            return self.colour
        return "light on dark" if self.inverted else "dark on light"

    @property
    def shape(self):
        return self.grey.shape


def _flatten_alpha(rgb, alpha, maxval):
    # composite onto white: c * a + max * (1 - a), in integers
    a = alpha.astype(np.uint32)
    out = (rgb.astype(np.uint32) * a[..., None] + maxval * (maxval - a[..., None])
           + maxval // 2) // maxval
    return out.astype(rgb.dtype)


def _to_channels(img, source):
    """Pillow image -> (channels array (H, W, C) uint8/uint16, maxval)."""
    mode = img.mode
    if mode in ("I;16", "I;16B", "I;16L", "I;16N"):
        arr = np.asarray(img).astype(np.uint16)
        return arr[..., None], 65535
    if mode == "I":
        arr = np.asarray(img)
        if arr.min() < 0 or arr.max() > 65535:
            raise InputError("32-bit integer pixel values outside 0..65535", source)
        return arr.astype(np.uint16)[..., None], 65535
    if mode == "F":
        arr = np.asarray(img, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            raise InputError("floating-point image contains NaN or infinity", source)
        lo, hi = float(arr.min()), float(arr.max())
        if hi <= lo:
            return np.zeros(arr.shape + (1,), np.uint16), 65535
        q = np.round((arr - lo) / (hi - lo) * 65535).astype(np.uint16)
        return q[..., None], 65535
    if mode == "L":
        return np.asarray(img)[..., None], 255  # no converted copy of a grey image
    if mode == "1":
        return np.asarray(img.convert("L"))[..., None], 255
    if mode == "LA" or mode == "La":
        arr = np.asarray(img.convert("LA"))
        return _flatten_alpha(arr[..., :1], arr[..., 1], 255), 255
    if mode == "P" and "transparency" not in img.info:
        return np.asarray(img.convert("RGB")), 255
    if mode in ("RGBA", "RGBa", "P", "PA"):
        arr = np.asarray(img.convert("RGBA"))
        return _flatten_alpha(arr[..., :3], arr[..., 3], 255), 255
    return np.asarray(img.convert("RGB")), 255


def polarity_samples(luma, target=1024 * 1024):
    """Two reductions of ``luma`` covering the whole image, of at most ``target`` pixels.

    The image is cut into blocks of ``k`` x ``k`` pixels, ``k`` the smallest that leaves at
    most ``target`` blocks, and each block is reduced to its smallest and to its largest
    value: in the block minima a dark line of any width stays connected (at least one
    block wide), in the block maxima a light one does, and the loops between lines more
    than a few blocks apart stay open. An image of at most ``target`` pixels is returned
    whole, twice.

    Returns
    -------
    low, high : ndarray, shape (ceil(H / k), ceil(W / k))
        Block minima and maxima.
    """
    from . import _kernels

    h, w = luma.shape
    if h * w <= target:
        return luma, luma
    k = int(np.ceil(np.sqrt(h * w / target)))
    while -(-h // k) * -(-w // k) > target:
        k += 1
    shape = (-(-h // k), -(-w // k))
    low = np.empty(shape, luma.dtype)
    high = np.empty(shape, luma.dtype)
    _kernels.block_minmax(luma, k, low, high)
    return low, high


def detect_polarity(luma, maxval, *, min_area=AnalysisConfig.min_area, target=1024 * 1024):
    """Whether the contact lines are the dark class of ``luma``.

    The two Otsu classes (the threshold of the histogram of the block minima and maxima
    below: of the whole image when it is small) are told apart by topology,
    not by their size: the lines form one connected network (few 8-connected components
    of at least ``min_area`` pixels), the loop interiors are many separate blobs
    (4-connected components of the class eroded by the 4-neighbourhood, at least
    ``min_area`` pixels, so that the pieces of a thin line do not count). Each hypothesis
    ("the dark class is the lines", "the light class is the lines") is scored by (loop
    blobs) / (line components); the higher score wins and a tie means dark lines. The
    whole image is judged: an image of more than ``target`` pixels through its block
    minima (for the dark-lines hypothesis) and maxima (light lines), see
    :func:`polarity_samples`, so that a network anywhere in a large image is seen.

    Parameters
    ----------
    luma : ndarray of uint8 or uint16, shape (H, W)
    maxval : int
    min_area : int
    target : int
        Pixels (blocks) examined at most per hypothesis.

    Returns
    -------
    bool
        True for dark lines on a light background.
    """
    from . import _kernels
    from .segment import components, otsu_of_histogram

    low, high_img = polarity_samples(luma, target)
    # Otsu on the histogram of the block minima and maxima together: every block's
    # extremes, so an image that is not uniform never gives a uniform sample (and an
    # image of at most ``target`` pixels gives its own histogram, twice)
    hist = np.zeros(maxval + 1, np.int64)
    _kernels.histogram(low, hist)
    _kernels.histogram(high_img, hist)
    t = otsu_of_histogram(hist)

    def score(img, lines_value):
        high = img > t
        core = np.empty_like(high)
        # 8-connected line components, by our own kernel (scipy.ndimage.label with a
        # 3 x 3 structure gives the same): importing scipy cost more than this whole test
        _, n, sizes = components(high, lines_value, conn8=True)
        n_lines = int((sizes[1:n + 1] >= min_area).sum())
        # a loop interior has pixels whose 4 neighbours are all inside it; the pieces of a
        # one-pixel line (what the other hypothesis would call loops) have none
        _kernels.erode4(high, not lines_value, core)
        _, n, sizes = components(core)
        n_loops = int((sizes[1:n + 1] >= min_area).sum())
        return n_loops / max(n_lines, 1)

    score_dark = score(low, False)
    score_light = score(high_img, True)
    return not (score_light > score_dark)


def as_contact_image(array, *, lines="auto", source="<array>", maxval=None,
                     min_area=AnalysisConfig.min_area, colour=None, tolerance=None):
    """Build a :class:`ContactImage` from an array.

    Parameters
    ----------
    array : ndarray, shape (H, W), (H, W, 3) or (H, W, 4)
        uint8, uint16, bool or float in [0, 1]. A 4th channel is alpha (flattened onto
        white).
    lines : {"auto", "dark", "light"}
        Polarity of the contact lines; ``"auto"`` detects it (:func:`detect_polarity`).
    source : str
        Name used in error messages.
    maxval : int, optional
        Full-scale value; by default 255 for uint8/bool/float and 65535 for uint16.
    min_area : int
        Component size used by the polarity detection.
    colour : str, optional
        Select the lines by their colour instead of their darkness: a colour name or
        ``#rrggbb``, ``"colormap"`` (any saturated colour) or ``"auto"`` (see
        :func:`mesoloop.image.colour.choose_colour`); black and white mean dark and light
        lines. ``lines`` is then ignored.
    tolerance : float, optional
        Hue tolerance of ``colour``, degrees (default
        :data:`mesoloop.image.colour.DEFAULT_TOLERANCE`).

    Returns
    -------
    ContactImage
    """
    if lines not in ("auto", "dark", "light"):
        raise InputError(f"lines must be 'auto', 'dark' or 'light', not {lines!r}", source)
    a = np.asarray(array)
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (1, 3, 4)):
        raise InputError(f"image array must be (H, W), (H, W, 3) or (H, W, 4), "
                         f"not {a.shape}", source)
    if a.dtype == bool:
        a = a.astype(np.uint8) * 255
    elif a.dtype.kind == "f":
        if not np.all(np.isfinite(a)):
            raise InputError("image contains NaN or infinity", source)
        a = np.round(np.clip(a, 0.0, 1.0) * 255).astype(np.uint8)
    elif a.dtype not in (np.uint8, np.uint16):
        if a.dtype.kind not in "iu" or a.min() < 0 or a.max() > 65535:
            raise InputError(f"image dtype {a.dtype} with values outside 0..65535", source)
        a = a.astype(np.uint16)
    if maxval is None:
        maxval = 255 if a.dtype == np.uint8 else 65535
    if a.ndim == 2:
        a = a[..., None]
    if a.shape[2] == 4:
        a = _flatten_alpha(a[..., :3], a[..., 3], maxval)
    return _from_channels(a, maxval, lines, source, min_area, colour, tolerance)


def _from_channels(a, maxval, lines, source, min_area, colour=None, tolerance=None):
    h, w = a.shape[:2]
    if h < _MIN_SIDE or w < _MIN_SIDE:
        raise InputError(f"image is {w}x{h} pixels; at least {_MIN_SIDE}x{_MIN_SIDE} "
                         "is needed to hold a contact loop", source)
    if colour is not None:
        from .colour import parse_lines

        spec = parse_lines(colour)
        if spec[0] in ("dark", "light"):
            lines = spec[0]
        else:
            return _colour_image(a, maxval, spec, tolerance, source)
    dtype = a.dtype
    if a.shape[2] == 1:
        luma = a[..., 0]
        lo = hi = luma
    else:
        # integer mean of the channels as the luminance for the polarity test
        luma = (a.astype(np.uint32).sum(axis=2) // a.shape[2]).astype(dtype)
        lo = hi = None
    vmin, vmax = int(luma.min()), int(luma.max())
    if vmin == vmax:
        raise InputError(f"image is uniform (every pixel is {vmin}): no contact lines",
                         source)
    if lines == "auto":
        dark = detect_polarity(luma, maxval, min_area=min_area)
    else:
        dark = lines == "dark"
    if a.shape[2] != 1:
        del luma
        if dark:
            lo = a.min(axis=2)
        else:
            hi = a.max(axis=2)
    if dark:
        grey = np.subtract(dtype.type(maxval), lo, dtype=dtype)
    else:
        grey = np.ascontiguousarray(hi)
    if int(grey.min()) == int(grey.max()):
        raise InputError("image has no contrast left after colour reduction", source)
    return ContactImage(grey=grey, maxval=int(maxval), inverted=not dark, source=str(source))


def _colour_image(a, maxval, spec, tolerance, source):
    """The lines of one colour (``spec`` from :func:`~mesoloop.image.colour.parse_lines`)
    as a lines-bright grey."""
    from . import colour as col

    if a.shape[2] == 1:
        raise InputError("is a grey image: it has no line colour to select (leave out "
                         "--lines, or use --invert)", source)
    rgb = a if maxval == 255 else (a.astype(np.uint32) * 255 // maxval).astype(np.uint8)
    tol = col.DEFAULT_TOLERANCE if tolerance is None else float(tolerance)
    if spec[0] == "auto":
        name, grey = col.choose_colour(rgb, tolerance=tol, source=source)
        label = f"{name} (auto)"
    elif spec[0] == "colormap":
        grey, label = col.colour_strength(rgb, None), "colormap"
    else:
        grey, label = col.colour_strength(rgb, spec[1], tol), spec[2]
    if int(grey.max()) == int(grey.min()):
        raise InputError(f"no pixel has the line colour {label} (hue within {tol:g} "
                         "degrees); try --lines auto or another colour", source)
    return ContactImage(grey=grey, maxval=255, inverted=False, source=str(source),
                        colour=label)


def read_image(path, *, lines="auto", max_pixels=DEFAULT_MAX_PIXELS,
               min_area=AnalysisConfig.min_area, colour=None, tolerance=None):
    """Read a contact-network image file.

    Parameters
    ----------
    path : str or os.PathLike
        A PNG, JPEG, TIFF or BMP file (any format Pillow opens).
    lines : {"auto", "dark", "light"}
        Polarity of the contact lines; ``"auto"`` detects it.
    max_pixels : int
        Files whose header announces more pixels are refused before decoding (guard
        against decompression bombs).
    min_area : int
        Component size used by the polarity detection.
    colour, tolerance
        Select the lines by their colour (see :func:`as_contact_image`).

    Returns
    -------
    ContactImage

    Raises
    ------
    InputError
        Not an image, truncated, too large, too small, or uniform.
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder, not an image file", path)
    if not path.is_file():
        raise InputError("no such file", path)
    try:
        with warnings.catch_warnings():
            # our own pixel limit below replaces Pillow's bomb warning
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as img:
                w, h = img.size
                if w * h > max_pixels:
                    raise InputError(f"image is {w}x{h} = {w * h} pixels, more than the "
                                     f"limit of {max_pixels} (decompression bomb guard)",
                                     path)
                if img.format == "PNG":
                    # a PNG cut after its last pixel data still decodes; verify() walks
                    # the chunks to IEND and checks their CRCs
                    img.verify()
            with Image.open(path) as img:
                if getattr(img, "n_frames", 1) > 1:
                    img.seek(0)
                img.load()
                channels, maxval = _to_channels(img, path)
                rendering = _rendering_mapping(img, path)
    except InputError:
        raise
    except UnidentifiedImageError:
        raise InputError("not an image file that can be read (PNG, JPEG, TIFF, BMP)",
                         path) from None
    except Image.DecompressionBombError as exc:
        raise InputError(f"refused as a decompression bomb ({exc})", path) from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise InputError(f"cannot decode the image ({exc})", path) from None
    ci = _from_channels(channels, maxval, lines, path, min_area, colour, tolerance)
    return replace(ci, rendering=rendering) if rendering is not None else ci


def _rendering_mapping(img, path):
    """The pixel mapping a mesoloop rendering stored in the file, or None.

    None also when the stored image size is not the file's: an image rescaled or cropped
    after rendering (by a tool that kept the text) no longer has that mapping.
    """
    text = None
    if img.format == "PNG":
        chunks = getattr(img, "text", {})
        if not chunks:
            return None  # nothing to look at: spare the import of mesoloop.network
        from ..network.render import RENDERING_KEY

        text = chunks.get(RENDERING_KEY)
    elif img.format == "TIFF":
        desc = img.tag_v2.get(270)
        if not isinstance(desc, str):
            return None
        from ..network.render import RENDERING_KEY

        if desc.startswith(RENDERING_KEY + " "):
            text = desc[len(RENDERING_KEY) + 1:]
    if text is None:
        return None
    bad = InputError(f"its {RENDERING_KEY} entry is not a valid pixel mapping (px_per_m > 0, "
                     "origin [x, y], margin_px >= 0, size [width, height])", path)
    try:
        m = json.loads(text)
        origin, size = m["origin"], m["size"]
        if not (isinstance(origin, list) and len(origin) == 2
                and isinstance(size, list) and len(size) == 2):
            raise bad
        out = {"px_per_m": float(m["px_per_m"]),
               "origin": [float(origin[0]), float(origin[1])],
               "margin_px": float(m["margin_px"])}
        size = (int(size[0]), int(size[1]))
    except (ValueError, KeyError, TypeError, OverflowError, RecursionError):
        raise bad from None
    if not (np.isfinite(out["px_per_m"]) and out["px_per_m"] > 0
            and np.all(np.isfinite(out["origin"])) and np.isfinite(out["margin_px"])
            and out["margin_px"] >= 0):
        raise bad
    return out if size == tuple(img.size) else None


def flatten_background(image, size):
    """Even out uneven illumination before thresholding (not part of the paper).

    The local background level (in the lines-bright grey) is the minimum over a
    ``size`` x ``size`` window, smoothed by a mean over the same window; ``size`` must be
    larger than twice the line width so that every window holds background. For dark lines
    on a light background the light is taken as multiplicative (a photograph):
    ``g' = maxval (g - b) / (maxval - b)``; for light lines on dark, additive:
    ``g' = g - b``.

    Parameters
    ----------
    image : ContactImage
    size : int
        Window in pixels (>= 3).

    Returns
    -------
    ContactImage
        Same dtype and polarity, background flattened to 0.
    """
    from scipy import ndimage

    size = int(size)
    if size < 3:
        raise InputError(f"background window must be >= 3 pixels, not {size}", image.source)
    g = image.grey
    b = ndimage.minimum_filter(g, size=size).astype(np.float32)
    b = ndimage.uniform_filter(b, size=size)
    out = g.astype(np.float32) - b
    if not image.inverted:
        out *= image.maxval / np.maximum(image.maxval - b, 1.0)
    del b
    np.clip(out, 0, image.maxval, out=out)
    grey = np.round(out).astype(g.dtype)
    if int(grey.min()) == int(grey.max()):
        raise InputError("image has no contrast left after flattening the background",
                         image.source)
    return ContactImage(grey=grey, maxval=image.maxval, inverted=image.inverted,
                        source=image.source)

