"""The 2D DEM engine and the paper's biaxial compression protocol.

:class:`DEMSystem` is the engine (disks between four rigid walls, PFC's linear model with
the deformability method, local damping, servo walls); :func:`run_biaxial` runs the paper's
isotropic and biaxial stages on it and writes a run directory. Importing this package
compiles nothing: the kernels compile (and are cached on disk) at their first call.

Snapshots are written for OVITO or ParaView by :mod:`mesoloop.export` (formerly
``mesoloop.dem.export``; it needs :mod:`mesoloop.network`, which the engine does not).
"""

from .biaxial import HISTORY_COLUMNS, BiaxialResult, record_strains, run_biaxial, system_from_config
from .engine import WALL_NAMES, BlowUpError, DEMSystem, Measurement, critical_time_step
from .interface import EngineParameters
from .sample import make_sample

__all__ = [
    "DEMSystem",
    "EngineParameters",
    "Measurement",
    "BlowUpError",
    "critical_time_step",
    "WALL_NAMES",
    "make_sample",
    "run_biaxial",
    "record_strains",
    "system_from_config",
    "BiaxialResult",
    "HISTORY_COLUMNS",
]
