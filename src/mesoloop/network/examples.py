"""The bundled example network (made by ``tools/make_example_network.py``)."""

from importlib.resources import files

__all__ = ["example_files", "example_network"]


def example_files():
    """Paths of the bundled example: ``(particles.csv, contacts.csv)``.

    A dense frictionless packing of 1,000 disks (diameters uniform in [0.8, 1.2] mm) between
    four walls (ids -1 to -4), in metres, with normal forces in N.

    Returns
    -------
    particles, contacts : str
        The two CSV files (:func:`mesoloop.network.read_csv_network` reads them).
    """
    root = files("mesoloop") / "data"
    return str(root / "example_particles.csv"), str(root / "example_contacts.csv")


def example_network():
    """The bundled example as a :class:`ContactNetwork`.

    Returns
    -------
    ContactNetwork
        1,000 disks, their contacts and normal forces (:func:`example_files`).
    """
    from .readers import read_csv_network

    return read_csv_network(*example_files())
