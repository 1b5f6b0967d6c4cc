"""Damage for fault-injection tests: cut files, flip bits, and check what a reader says.

Every damaged file must give one of two outcomes: an :class:`~mesoloop.InputError` whose one
line names the file, or (where the damage leaves a valid file) the result that an
independent reading of the damaged bytes gives. Anything else (a traceback, a result that
differs from the bytes) is a failure.
"""

import numpy as np

from mesoloop import InputError


def cut_offsets(data, n_mid=6, seed=0):
    """Offsets to cut ``data`` at: after every one of the first and last lines (line
    boundaries), and a few inside lines."""
    ends = [k + 1 for k, b in enumerate(data) if b == 0x0A][:-1]
    rng = np.random.default_rng(seed)
    inside = [k for k in range(1, len(data)) if data[k - 1] != 0x0A]
    picks = sorted(set(ends[:4] + ends[-4:]))
    mids = sorted(rng.choice(inside, size=min(n_mid, len(inside)), replace=False).tolist())
    return [(k, True) for k in picks] + [(k, False) for k in mids]


def flip_positions(data, n=40, seed=1):
    """Bit positions (byte, bit) to flip, spread over the file."""
    rng = np.random.default_rng(seed)
    return [(int(b), int(rng.integers(8))) for b in rng.choice(len(data), size=min(n, len(data)),
                                                                  replace=False)]


def flipped(data, byte, bit):
    out = bytearray(data)
    out[byte] ^= 1 << bit
    return bytes(out)


def outcome(read, path, *others):
    """``("error", message)`` or ``("result", value)``; the error must begin with ``path``
    (or one of ``others``: a particles file cut after a row is valid, and then the
    contacts to the particles it lost are the fault, named with both files)."""
    try:
        return "result", read()
    except InputError as exc:
        text = str(exc)
        # "FILE: ..." or, for a selection of its rows, "FILE (12 rows of ...): ..."
        assert any(text.startswith((f"{p}:", f"{p} (")) for p in (path, *others)), text
        assert str(path) in text, text
        assert "\n" not in text, text
        return "error", text
