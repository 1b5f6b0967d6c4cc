"""The one exception type that user mistakes raise.

Every public function that reads or validates user input raises :class:`InputError` with a
single sentence naming the source (a file, or an argument) and what is wrong with it. The
command line turns it into one line on stderr and exit code 2; anything else escaping is a
bug in mesoloop and keeps its traceback.
"""

__all__ = ["InputError", "BlowUpError", "WriteError"]


class InputError(ValueError):
    """Bad input from the user: one clear sentence naming the source and the problem.

    Parameters
    ----------
    message : str
        What is wrong, e.g. ``"column 'radius' is missing"``.
    source : str or os.PathLike, optional
        The file or argument the problem is in. When given, the message reads
        ``"<source>: <message>"``.
    """

    def __init__(self, message, source=None):
        self.source = None if source is None else str(source)
        self.reason = str(message)
        text = self.reason if self.source is None else f"{self.source}: {self.reason}"
        super().__init__(text)


class BlowUpError(RuntimeError):
    """A simulation went bad (a non-finite value, or a disk left the box).

    Not a user mistake in the usual sense: the parameters passed their checks, but the run
    they made is unstable. The command line prints it as one line with exit code 3; the
    message names the step and the disk, and the run's last checkpoint is kept.

    Attributes
    ----------
    step : int
        The step at the end of which it was seen.
    """

    def __init__(self, message, step):
        self.step = int(step)
        super().__init__(message)


class WriteError(Exception):
    """A file could not be written (a full disk, a file size limit, a read-only folder).

    Not a user mistake, and not a bug: the command line prints it as one line naming the
    file and the reason, with exit code 2. Nothing half-written is left (every write goes
    to a temporary name first), so the same command, or ``--resume``, carries on once there
    is room.

    Parameters
    ----------
    path : str or os.PathLike
        The file that could not be written.
    reason : str
        The system's reason, e.g. ``"No space left on device"``.
    """

    def __init__(self, path, reason):
        self.path, self.reason = str(path), str(reason)
        super().__init__(self.path, self.reason)  # both in args: it pickles from a worker

    def __str__(self):
        return (f"{self.path}: cannot be written: {self.reason}; nothing half-written is "
                "left, so run the command again (or resume it) once there is room")
