"""The 2D DEM engine and the paper's biaxial compression protocol.

:class:`DEMSystem` is the engine (disks between four rigid walls, PFC's linear model with
the deformability method, local damping, servo walls); :func:`run_biaxial` runs the paper's
isotropic and biaxial stages on it and writes a run directory; :func:`export_snapshot`
writes a snapshot for OVITO or ParaView. Importing this package compiles nothing: the
kernels compile (and are cached on disk) at their first call.
"""

from .biaxial import HISTORY_COLUMNS, BiaxialResult, record_strains, run_biaxial, system_from_config
from .engine import WALL_NAMES, BlowUpError, DEMSystem, Measurement, critical_time_step
from .interface import EngineParameters
from .export import export_series, export_snapshot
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
    "export_snapshot",
    "export_series",
]
