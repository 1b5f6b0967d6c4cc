"""One way to show progress on every long command (tqdm on stderr).

Every command that runs for long (``simulate``, ``analyse``, ``image``, ``run``) takes
``--progress/--no-progress`` and makes its bars here, so that they all behave alike: a
bar that refreshes twice a second on a terminal, and a line every 30 s when stderr is a
file or a pipe (a redirected run would otherwise fill its log with bar updates).
"""

import sys

__all__ = ["progress_bar", "progress_write"]


def progress_bar(iterable=None, *, total=None, desc=None, unit="it", fmt=None, enabled=True):
    """A tqdm bar on stderr, or a silent stand-in when ``enabled`` is False.

    Parameters
    ----------
    iterable : iterable, optional
        Wrapped and iterated as by ``tqdm(iterable)``.
    total : float, optional
    desc, unit : str
    fmt : str, optional
        tqdm's ``bar_format``.
    enabled : bool

    Returns
    -------
    tqdm.tqdm
    """
    from tqdm import tqdm

    interval = 0.5 if sys.stderr.isatty() else 30.0
    return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr,
                disable=not enabled, mininterval=interval, maxinterval=max(10.0, interval),
                bar_format=fmt, dynamic_ncols=True)


def progress_write(line):
    """Print a line on stderr above any open bar."""
    from tqdm import tqdm

    tqdm.write(line, file=sys.stderr)
