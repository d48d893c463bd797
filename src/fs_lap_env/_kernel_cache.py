"""No stale compiled kernels: Numba's on-disk cache dropped when a source the kernels compile from changed.

Numba's cache (``cache=True``) keys each compiled function on the file that defines it, not on
the modules it inlines or whose constants it freezes (``sim.schema``, ``sim.layout``,
``sim.observe``, ``models.vehicle`` …): after an edit to one of those, an unchanged
``sim/kernel.py`` would load kernels compiled from the old code. So at ``import fs_lap_env``,
before anything compiles, ``refresh_kernel_cache`` digests every source the kernels can compile
from (the package's top-level modules and the ``models``, ``solvers`` and ``sim`` folders: the
layers at or below ``sim``, which is all a kernel may import) and compares the digest with the
stamp kept beside the cache files (``__pycache__/kernel-sources.sha256`` in the package). On a
mismatch it removes this package's cache files (``*.nbi`` / ``*.nbc`` in those folders'
``__pycache__``) and writes the new stamp, so the next call compiles afresh.

Only Numba's documented default location (``__pycache__`` beside each source) is handled; where
it cannot be written (a read-only install) nothing is removed or written and the import goes on.
Nothing in the user's environment is read or set.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Sequence
from pathlib import Path

PACKAGE_ROOT = Path(__file__).resolve().parent
# the folders (besides the package's top-level modules) whose sources the kernels compile from
KERNEL_FOLDERS: tuple[str, ...] = ("models", "solvers", "sim")
STAMP_NAME = "kernel-sources.sha256"
CACHE_SUFFIXES = (".nbi", ".nbc")


def kernel_sources(root: Path, folders: Sequence[str]) -> list[Path]:
    """The ``.py`` files at the top of ``root`` and anywhere under ``root / folder``, sorted."""
    files = list(root.glob("*.py"))
    for folder in folders:
        files.extend((root / folder).rglob("*.py"))
    return sorted(f for f in files if "__pycache__" not in f.parts)


def source_digest(root: Path, folders: Sequence[str]) -> str:
    """SHA-256 over the kernel sources' paths (relative to ``root``) and contents."""
    h = hashlib.sha256()
    for f in kernel_sources(root, folders):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(f.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def cache_files(root: Path, folders: Sequence[str]) -> list[Path]:
    """This package's Numba cache files: ``*.nbi`` / ``*.nbc`` in the ``__pycache__`` beside each
    kernel source."""
    dirs = {f.parent / "__pycache__" for f in kernel_sources(root, folders)}
    return sorted(p for d in dirs if d.is_dir() for p in d.iterdir() if p.suffix in CACHE_SUFFIXES)


def _remove(paths: Iterable[Path]) -> int:
    removed = 0
    for p in paths:
        try:
            p.unlink()
            removed += 1
        except FileNotFoundError:  # (another process removed it first)
            pass
        except OSError:  # read-only: Numba cannot have written a newer one there either
            pass
    return removed


def refresh_kernel_cache(root: Path = PACKAGE_ROOT, folders: Sequence[str] = KERNEL_FOLDERS) -> bool:
    """Remove ``root``'s Numba cache files when its kernel sources differ from those the stamp
    ``root/__pycache__/kernel-sources.sha256`` records, then record the current ones; True when the
    stamp was stale (or missing). Never raises for an unreadable or read-only install."""
    try:
        digest = source_digest(root, folders)
    except OSError:
        return False
    stamp = root / "__pycache__" / STAMP_NAME
    try:
        if stamp.read_text().strip() == digest:
            return False
    except (OSError, UnicodeDecodeError):
        pass
    try:
        _remove(cache_files(root, folders))
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{STAMP_NAME}.{digest[:12]}.tmp")
        tmp.write_text(digest + "\n")
        tmp.replace(stamp)  # (atomic: a process reading it sees the old stamp or the new one)
    except OSError:
        pass
    return True


refresh_kernel_cache()  # at import of the package (its first import), before anything compiles
