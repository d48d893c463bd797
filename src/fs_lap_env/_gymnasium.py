"""Gymnasium, imported so that importing the package changes nothing in ``os.environ``.

Gymnasium's first import sets ``PYGAME_HIDE_SUPPORT_PROMPT`` (the package draws no pygame
window); this module imports it first and puts that variable back as the user had it.
"""

import os

_before = os.environ.get("PYGAME_HIDE_SUPPORT_PROMPT")

import gymnasium  # noqa: E402, F401

if _before is None:
    os.environ.pop("PYGAME_HIDE_SUPPORT_PROMPT", None)
else:
    os.environ["PYGAME_HIDE_SUPPORT_PROMPT"] = _before
