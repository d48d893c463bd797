"""fs-lap-env: exact QSS lap-time simulation and a Gymnasium lap environment for Formula Student."""

import os as _os

# Numba's OpenMP threads spin while waiting by default; on a small shared machine the
# spinning steals the cores the other threads need (17x slower measured on 2 cores; two 1 024-car
# vector envs at once with GOMP_SPINCOUNT=100000: 1.4 M env-steps/s each, against 7.7-8.2 M
# waiting passively). GNU libgomp still honours a GOMP_SPINCOUNT the user sets (opt-in for a
# machine the job has to itself: docs/environment.md, "Speed").
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from fs_lap_env.errors import InputError  # noqa: E402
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
