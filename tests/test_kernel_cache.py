"""No stale kernels (``fs_lap_env._kernel_cache``): Numba's on-disk cache keys a compiled function on
its own file only, so an edit to a module it reads (a constant, an inlined helper) would load the
old kernel; the package drops its cache files when any kernel source changed."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from fs_lap_env import _kernel_cache as kc

KERNEL = textwrap.dedent("""
    from numba import njit

    from pkg.consts import GAIN


    @njit(cache=True)
    def scaled(x):
        return GAIN * x
""")

RUN = textwrap.dedent("""
    import sys
    from pathlib import Path

    sys.path.insert(0, sys.argv[1])
    if sys.argv[2] == "guard":
        from fs_lap_env._kernel_cache import refresh_kernel_cache

        refresh_kernel_cache(Path(sys.argv[1]) / "pkg", ())
    from pkg.kern import scaled

    print(scaled(1.5))
""")


def _package(tmp_path: Path, gain: float) -> Path:
    pkg = tmp_path / "pkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "consts.py").write_text(f"GAIN = {gain!r}\n")
    (pkg / "kern.py").write_text(KERNEL)
    return pkg


def _run(tmp_path: Path, mode: str) -> float:
    src = Path(kc.__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", RUN, str(tmp_path), mode], capture_output=True, text=True,
                         check=True, env={"PYTHONPATH": str(src), "PATH": "/usr/bin:/bin"})
    return float(out.stdout.split()[-1])


@pytest.mark.slow
def test_an_edited_constant_module_recompiles_the_kernel_that_reads_it(tmp_path):
    pkg = _package(tmp_path, 2.0)
    assert _run(tmp_path, "guard") == 3.0
    cached = kc.cache_files(pkg, ())
    assert {p.suffix for p in cached} == {".nbi", ".nbc"}  # the kernel was cached
    assert (pkg / "__pycache__" / kc.STAMP_NAME).read_text().strip() == kc.source_digest(pkg, ())

    (pkg / "consts.py").write_text("GAIN = 4.0\n")  # kern.py itself unchanged
    assert _run(tmp_path, "plain") == 3.0  # Numba alone loads the stale kernel
    assert _run(tmp_path, "guard") == 6.0  # the guard dropped it: compiled from the edited source
    assert (pkg / "__pycache__" / kc.STAMP_NAME).read_text().strip() == kc.source_digest(pkg, ())

    # a stamp of other sources (an edit since): the cache files go before anything compiles
    before = kc.cache_files(pkg, ())
    assert before
    (pkg / "__pycache__" / kc.STAMP_NAME).write_text("0" * 64 + "\n")
    assert kc.refresh_kernel_cache(pkg, ()) is True
    assert kc.cache_files(pkg, ()) == []
    assert kc.refresh_kernel_cache(pkg, ()) is False  # stamp current: nothing to do
    assert _run(tmp_path, "guard") == 6.0


def test_the_digest_covers_every_layer_a_kernel_compiles_from(tmp_path):
    pkg = _package(tmp_path, 2.0)
    (pkg / "sim").mkdir()
    (pkg / "envs").mkdir()
    (pkg / "sim" / "schema.py").write_text("N = 1\n")
    (pkg / "envs" / "lap.py").write_text("X = 1\n")
    d0 = kc.source_digest(pkg, ("sim",))
    (pkg / "sim" / "schema.py").write_text("N = 2\n")
    d1 = kc.source_digest(pkg, ("sim",))
    (pkg / "consts.py").write_text("GAIN = 5.0\n")
    d2 = kc.source_digest(pkg, ("sim",))
    (pkg / "envs" / "lap.py").write_text("X = 2\n")  # above the kernels: no recompile
    assert len({d0, d1, d2}) == 3 and kc.source_digest(pkg, ("sim",)) == d2
    real = {p.relative_to(kc.PACKAGE_ROOT).as_posix() for p in kc.kernel_sources(kc.PACKAGE_ROOT,
                                                                                  kc.KERNEL_FOLDERS)}
    assert {"sim/schema.py", "sim/layout.py", "sim/observe.py", "sim/kernel.py", "models/vehicle.py",
            "solvers/qss_grid.py"} <= real
    assert not any(p.startswith(("envs/", "rl/", "cli/", "report/")) for p in real)


def test_a_read_only_install_imports_quietly(tmp_path, monkeypatch):
    pkg = _package(tmp_path, 2.0)
    (pkg / "__pycache__").mkdir()
    stale = pkg / "__pycache__" / "kern.scaled-7.py311.nbi"
    stale.write_bytes(b"x")

    def refuse(*args, **kwargs):
        raise PermissionError("read-only file system")

    monkeypatch.setattr(Path, "unlink", refuse)
    monkeypatch.setattr(Path, "write_text", refuse)
    monkeypatch.setattr(Path, "mkdir", refuse)
    assert kc.refresh_kernel_cache(pkg, ()) is True  # stale, but nothing could be removed: no error
    assert stale.exists()
    monkeypatch.undo()
    monkeypatch.setattr(Path, "read_bytes", refuse)
    assert kc.refresh_kernel_cache(pkg, ()) is False  # sources unreadable: nothing done, no error


def test_the_package_refreshes_the_cache_before_anything_else_imports():
    init = Path(kc.__file__).with_name("__init__.py")
    first = next(n for n in ast.parse(init.read_text()).body if isinstance(n, (ast.Import, ast.ImportFrom)))
    assert isinstance(first, ast.ImportFrom) and first.module == "fs_lap_env" \
        and [a.name for a in first.names] == ["_kernel_cache"]
    stamp = kc.PACKAGE_ROOT / "__pycache__" / kc.STAMP_NAME
    if stamp.parent.is_dir() and stamp.exists():  # (a writable install: the import wrote it)
        assert stamp.read_text().strip() == kc.source_digest(kc.PACKAGE_ROOT, kc.KERNEL_FOLDERS)
