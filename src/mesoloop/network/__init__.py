"""Contact networks: the contact graph, exact contact loops, images, and file readers.

The public API::

    net = ContactNetwork(positions, radii, contacts, ...)   # or a reader below
    loops = find_loops(net)            # bounded faces of the planar contact graph
    euler_check(net, loops)            # Nl = Nc - Np + C
    img = render_network(net, px_per_diameter=20)            # contact-network image
"""

from .core import ContactNetwork, rattler_mask
from .loops import Loops, euler_check, find_loops
from .formats import (read_csv_network, read_lammps_dump, read_network, read_rigidlibrary,
                      read_snapshot)
from .render import Rendering, render_network

__all__ = [
    "ContactNetwork",
    "Loops",
    "Rendering",
    "euler_check",
    "find_loops",
    "read_csv_network",
    "read_lammps_dump",
    "read_network",
    "read_rigidlibrary",
    "rattler_mask",
    "read_snapshot",
    "render_network",
]
