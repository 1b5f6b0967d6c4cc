"""mesoloop: contact loops and meso-structure of 2D granular assemblies.

The package is organised in layers (see the project's design notes):

``mesoloop.network``
    contact graph, exact contact loops, rendering, readers of foreign formats.
``mesoloop.image``
    contact loops recognised from contact-network images (Q-Y technique).
``mesoloop.dem``
    the 2D DEM engine and the biaxial compression protocol.
``mesoloop.indexes``
    loop tables -> meso-structural indexes (number and area fractions).
``mesoloop.stats``
    Pearson matrix, PCA with varimax, component scores, multiple regression.

Importing :mod:`mesoloop` loads no compiled kernel and changes no global state.
"""

from ._version import __version__
from .errors import InputError, WriteError

__all__ = ["InputError", "WriteError", "__version__"]
