"""fs-lap-env: exact QSS lap-time simulation and a Gymnasium lap environment for Formula Student."""

from fs_lap_env import _kernel_cache  # noqa: F401  (first: stale kernel caches dropped before any compile)
from fs_lap_env import _gymnasium  # noqa: F401  (Gymnasium imported, os.environ left as it was)
from fs_lap_env.errors import InputError
from fs_lap_env.solvers.qss_grid import QSSResult, batch_lap_times, lap_time, solve_qss
from fs_lap_env.models.track import Track, load_track, track_names
from fs_lap_env.models.vehicle import VehicleParams, load_vehicle, preset_names

__version__ = "0.1.0"

__all__ = [
    "InputError", "QSSResult", "Track", "VehicleParams", "batch_lap_times", "lap_time",
    "load_track", "load_vehicle", "preset_names", "solve_qss", "track_names",
]

from fs_lap_env.registration import register_envs as _register_envs

_register_envs()
