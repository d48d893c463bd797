"""Where the shipped data (tracks, vehicle presets) lives, installed or in a checkout."""

from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def data_dir(kind: str) -> Path:
    """Folder of shipped ``kind`` files ("tracks" or "presets").

    A wheel carries them inside the package (``fs_lap_env/tracks``); an editable
    install of a checkout reads the repository's top-level ``tracks/``.
    """
    inside = _PACKAGE_DIR / kind
    if inside.is_dir():
        return inside
    checkout = _PACKAGE_DIR.parents[1] / kind
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(f"fs_lap_env data folder '{kind}' is missing from {inside}")
