"""The one-format readers, by their first name: they live in :mod:`mesoloop.network.formats`.

:func:`read_csv_network`, :func:`read_lammps_dump`, :func:`read_rigidlibrary`,
:func:`read_snapshot` and :func:`read_network` are the registry's parsers called directly
(the same code and errors as :func:`mesoloop.network.formats.read_frame`); this module
keeps the import path they had.
"""

from .formats import (read_csv_network, read_lammps_dump, read_network, read_rigidlibrary,
                      read_snapshot)

__all__ = ["read_csv_network", "read_lammps_dump", "read_network", "read_rigidlibrary",
           "read_snapshot"]
