"""Contact-network images like the paper's Figure 1b: branch lines on white."""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import atomic_path
from ..config import AnalysisConfig
from ..errors import InputError
from ._kernels import draw_segments

__all__ = ["Rendering", "render_network", "RENDERING_KEY"]

_MAX_PIXELS = 400_000_000
_FORMATS = {".png": "PNG", ".tif": "TIFF", ".tiff": "TIFF"}

#: Key of the PNG text chunk (and prefix of the TIFF image description) that holds a
#: rendering's pixel mapping, so that the image alone tells its scale.
RENDERING_KEY = "mesoloop-rendering"


@dataclass(frozen=True)
class Rendering:
    """A rendered contact-network image and its mapping from network coordinates.

    Attributes
    ----------
    image : ndarray of uint8, shape (H, W)
        Lines dark (0) on white (255).
    px_per_m : float
        Pixels per unit of the network's coordinates (per metre for SI data).
    origin : ndarray, shape (2,)
        Network coordinates ``(x_min, y_max)`` of the drawn extent, at pixel
        ``(margin, margin)``.
    margin : float
        White border in pixels around the particle centres' extent.
    """

    image: np.ndarray
    px_per_m: float
    origin: np.ndarray
    margin: float

    def world_to_pixel(self, xy):
        """Network coordinates (K, 2) -> pixel coordinates (K, 2) as ``(col, row)``.

        x goes right and y up in the network; rows go down in the image. Pixel ``(r, c)``
        has its centre at ``(col, row) = (c, r)``.

        Parameters
        ----------
        xy : (K, 2) array_like
            Points in the network's coordinates.

        Returns
        -------
        (K, 2) float64 ndarray
            ``(col, row)`` in pixels.
        """
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        col = (xy[:, 0] - self.origin[0]) * self.px_per_m + self.margin
        row = (self.origin[1] - xy[:, 1]) * self.px_per_m + self.margin
        return np.column_stack([col, row])

    def mapping(self):
        """The pixel mapping as a JSON-ready dict.

        Returns
        -------
        dict
            ``px_per_m`` (pixels per unit length), ``origin`` (the network point at the
            margin's top-left corner), ``margin_px`` and the image ``size`` [width,
            height] it belongs to.
        """
        h, w = self.image.shape
        return {"px_per_m": self.px_per_m, "origin": [float(v) for v in self.origin],
                "margin_px": self.margin, "size": [int(w), int(h)]}

    def save(self, path):
        """Write the image as PNG or TIFF (by suffix), atomically.

        The pixel mapping (:meth:`mapping`) goes into the file: a PNG text chunk, or the TIFF
        image description, under :data:`RENDERING_KEY`. :func:`mesoloop.image.read_image`
        reads it back, so loop areas come out in m^2 and ``mesoloop image --truth`` needs no
        render options.

        Parameters
        ----------
        path : str or os.PathLike
            ``.png``, ``.tif`` or ``.tiff``.
        """
        from PIL import Image
        from PIL.PngImagePlugin import PngInfo

        path = Path(path)
        fmt = _FORMATS.get(path.suffix.lower())
        if fmt is None:
            raise InputError("image must end in .png, .tif or .tiff", path)
        text = json.dumps(self.mapping())
        if fmt == "PNG":
            info = PngInfo()
            info.add_text(RENDERING_KEY, text)
            extra = {"pnginfo": info}
        else:
            extra = {"description": f"{RENDERING_KEY} {text}"}
        with atomic_path(path) as tmp:
            Image.fromarray(self.image).save(tmp, format=fmt, **extra)


def render_network(network, *, px_per_m=None, px_per_diameter=None,
                   line_width=AnalysisConfig.line_width, width_by_force=False, antialias=True, margin_px=10):
    """Draw the contact network: a line between the centres of every two touching particles.

    Wall contacts are not drawn (a :class:`ContactNetwork` holds particle-particle contacts
    only). The result is deterministic: the same network and options give the same pixels.

    Parameters
    ----------
    network : ContactNetwork
    px_per_m : float, optional
        Scale in pixels per unit of the network's coordinates.
    px_per_diameter : float, optional
        Scale in pixels per mean particle diameter (used when ``px_per_m`` is not given;
        default ``AnalysisConfig.px_per_diameter``, 20).
    line_width : float
        Line width in pixels; with ``width_by_force`` the width of a contact carrying the
        mean normal force.
    width_by_force : bool
        Width proportional to the contact's normal force (at least 1 px, so that every
        contact stays visible). Needs normal forces.
    antialias : bool
        Grey edge pixels by the covered fraction; off gives a pure black-and-white image.
    margin_px : int
        White border around the extent of the particle centres.

    Returns
    -------
    Rendering

    Notes
    -----
    In a periodic cell each branch is drawn from its first particle along the branch vector,
    so branches that cross the cell boundary reach outside the drawn extent and are clipped.
    """
    if px_per_m is None:
        d = 2.0 * float(np.mean(network.radii)) if network.n_particles else 1.0
        if px_per_diameter is None:
            px_per_diameter = AnalysisConfig.px_per_diameter
        px_per_m = float(px_per_diameter) / d
    px_per_m = float(px_per_m)
    if not np.isfinite(px_per_m) or px_per_m <= 0:
        raise InputError(f"scale must be positive, got {px_per_m} px per unit")
    if not line_width > 0:
        raise InputError(f"line width must be positive, got {line_width}")
    if margin_px < 0:
        raise InputError(f"margin must be >= 0, got {margin_px}")
    if network.n_particles == 0:
        raise InputError("the network has no particles to draw", network.source)
    lo = network.positions.min(axis=0)
    hi = network.positions.max(axis=0)
    w = int(np.ceil((hi[0] - lo[0]) * px_per_m + 2 * margin_px)) + 1
    h = int(np.ceil((hi[1] - lo[1]) * px_per_m + 2 * margin_px)) + 1
    if w * h > _MAX_PIXELS:
        raise InputError(f"the image would have {w} x {h} pixels; lower the scale")

    widths = np.full(network.n_contacts, float(line_width))
    if width_by_force:
        if network.normal_force is None:
            raise InputError("line width by force needs normal forces", network.source)
        f = np.abs(network.normal_force)
        mean = f[f > 0].mean() if np.any(f > 0) else 1.0
        widths = np.maximum(line_width * f / mean, 1.0)

    origin = np.array([lo[0], hi[1]])
    rend = Rendering(np.empty((0, 0), np.uint8), px_per_m, origin, float(margin_px))
    i = network.contacts[:, 0]
    p0 = rend.world_to_pixel(network.positions[i])
    p1 = rend.world_to_pixel(network.positions[i] + network.branch_vectors)
    cover = np.zeros((h, w), dtype=np.float32)
    draw_segments(cover, p0, p1, widths, bool(antialias))
    image = np.round(255.0 * (1.0 - cover)).astype(np.uint8)
    return Rendering(image, px_per_m, origin, float(margin_px))
