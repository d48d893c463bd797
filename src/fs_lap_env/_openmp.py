"""OpenMP settings for Numba's parallel kernels: passive waiting after a short bounded spin.

Numba's OpenMP threads (GNU libgomp) spin while waiting by default: 300 000 rounds, milliseconds.
On a small shared machine the spinning steals the cores the other threads need (17x slower
measured on 2 cores; two 1 024-car vector envs at once with GOMP_SPINCOUNT=100000, ~2 ms of
spinning after each step: 1.4 M env-steps/s each, against 7.7-8.2 M waiting passively). So the
package's threads wait passively (``OMP_WAIT_POLICY=PASSIVE``) after a short bounded spin: waking
a sleeping thread cost ~60 µs per parallel call on this 2-core machine, within the spin ~4 µs.
``SPIN_ROUNDS`` spin ~40-80 µs (a call 40 µs after the last one found the threads awake, one
160 µs after it did not): enough for back-to-back batched steps, too short to starve another
process.

libgomp reads its settings once, when it loads. ``load_threads`` (called before each of the
package's parallel kernels, ``numba.get_num_threads`` loads the threading layer) puts
``OMP_WAIT_POLICY`` and ``GOMP_SPINCOUNT`` into the environment for that moment only and takes
them out again: importing the package sets nothing in ``os.environ``, and child processes and
other OpenMP libraries see the environment as the user left it. Nothing is loaded on import: a
process forked after Numba's OpenMP started cannot use it (Numba stops such a child), and loading
the layer fixes ``multiprocessing``'s start method. A user's own value of either variable wins
(``GOMP_SPINCOUNT=0``: no spin). If libgomp was already loaded (PyTorch loads it on import), its
settings stay whatever they were then (docs/environment.md, "Speed").
"""

import os

SPIN_ROUNDS = "3000"
#: what ``load_threads`` sets while the threading layer loads, where the user set nothing
LOAD_SETTINGS = {"OMP_WAIT_POLICY": "PASSIVE", "GOMP_SPINCOUNT": SPIN_ROUNDS}
_loaded = False
# Numba's own reader of the calling thread's thread count (``numba.np.ufunc.parallel._get_num_threads``,
# a ctypes function bound when the layer loads), or None: ``num_threads``.
_read_thread_count = None


def load_threads() -> None:
    """Load Numba's threading layer with passive waiting after a spin of ``SPIN_ROUNDS``
    (``LOAD_SETTINGS``, each unless the user set it), in the environment only while it loads; once
    per process, before its first parallel kernel call (a no-op after)."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    ours = {key: value for key, value in LOAD_SETTINGS.items() if key not in os.environ}
    os.environ.update(ours)
    try:
        _load_layer()
    finally:
        for key in ours:
            os.environ.pop(key, None)


def _load_layer() -> None:
    global _read_thread_count
    import numba

    try:
        count = numba.get_num_threads()  # loads the threading layer (and libgomp, which reads its settings)
    except Exception:  # noqa: BLE001  (no usable threading layer: the parallel call itself says why)
        return
    reader = getattr(numba.np.ufunc.parallel, "_get_num_threads", None)
    try:
        if callable(reader) and reader() == count:
            _read_thread_count = reader
    except Exception:  # noqa: BLE001  (a Numba without it: num_threads asks get_num_threads)
        pass


def num_threads() -> int:
    """``numba.get_num_threads()`` (this thread's count, ``numba.set_num_threads`` included), read
    without its two locks once ``load_threads`` has loaded the layer: ~0.2 µs a call instead of
    ~1.7 µs, measured in one process on this 2-core host, where it is ~2 % of a parallel 1 024-car
    step. It reads the same thread-local count through Numba's own reader of it (a private name,
    checked against ``get_num_threads`` when the layer loads; without it, ``get_num_threads``)."""
    read = _read_thread_count
    if read is not None:
        count = read()
        if count > 0:
            return count
    import numba

    return numba.get_num_threads()
