"""Which compiled step kernel a batch runs: serial or parallel, whichever is faster here and now.

Both kernels give bit-identical results (tested), so the choice changes only the speed. On an
idle multi-core machine the parallel kernel wins from ~500 cars; on a loaded one (other
processes on the cores) its threads wait for each other at every step and the serial kernel
can be faster (measured on this 2-core machine under two PPO trainings: 1 024 cars, serial 580 µs,
parallel 750 µs per step). So ``KernelChoice`` times both for ``probe_steps`` calls, in alternating
runs of ``run_calls`` calls each, runs the one with the lower median for ``hold_steps`` calls, and
then times both again.

Runs, not call-by-call alternation: OpenMP's threads wake fast only within their short spin after
a parallel call (``fs_lap_env/__init__.py``: ~60 µs of 1 000 cars' parallel step when they had gone
to sleep, ~4 µs within the spin, measured here). Calls that follow each other that closely are
what the parallel kernel can win; alternating with the serial kernel put a whole serial step
between any two parallel calls, so every probed parallel call paid the wake-up and the serial
kernel was held even where back-to-back parallel steps were faster. A run's first parallel call
still pays it; the median of the runs does not see it. The first decision holds for only
``first_hold_steps`` calls: its calls also load the compiled kernels and first touch the batch's
memory, and in a benchmark it fell either way.

The later ones hold for ``hold_steps`` = 500 calls (was 2 000). On this shared 2-core host the second
core's speed changes in spells of tenths of a second to seconds: in one process the parallel
1 024-car kernel took 77-86 µs for three rounds and 61-67 µs after, the serial one 101-108 µs
throughout (same moments). A probe in a slow spell saw both kernels at ~105 µs, chose the serial
one, and held it for 2 000 steps, seven rounds of ``scripts/bench_env.py``, at 1.11-1.15 ×
CartPoleVectorEnv against 1.6-1.7 × with the parallel one. A probe costs its 8 calls of the slower
kernel: ~1 % of 500 steps at the 35 µs that separate them here.
"""

from __future__ import annotations

import time
from collections.abc import Callable


class KernelChoice:
    """The faster of two interchangeable kernels, by wall time measured on the calls themselves."""

    def __init__(self, serial: Callable, parallel: Callable, probe_steps: int = 16, hold_steps: int = 500,
                 run_calls: int = 4, first_hold_steps: int = 100,
                 clock: Callable[[], float] = time.perf_counter, prepare: Callable[[], None] | None = None):
        """``prepare`` (if given) runs once, before the parallel kernel's first call (the engine's:
        ``_openmp.load_threads``, so nothing loads OpenMP before a parallel call needs it)."""
        if not (run_calls >= 1 and probe_steps >= 2 * run_calls and probe_steps % (2 * run_calls) == 0):
            raise ValueError(f"KernelChoice: probe_steps = {probe_steps} must be a positive multiple of "
                             f"2 × run_calls = {2 * run_calls} (both kernels timed equally often)")
        self.kernels = (serial, parallel)
        self._prepare = prepare
        self.probe_steps = probe_steps
        self.run_calls = run_calls
        self.hold_steps = hold_steps
        self._next_hold = first_hold_steps
        self.clock = clock
        self._times: tuple[list[float], list[float]] = ([], [])
        self._probe_left = probe_steps
        self._hold_left = 0
        self.chosen = 1  # index of the kernel held (parallel until measured)

    def __call__(self, *args):
        """Run one of the kernels on ``args``; its result."""
        if self._hold_left > 0:
            self._hold_left -= 1
            return self.kernels[self.chosen](*args)
        k = ((self.probe_steps - self._probe_left) // self.run_calls) % 2  # serial's run first
        if k == 1 and self._prepare is not None:
            self._prepare()
            self._prepare = None
        t0 = self.clock()
        result = self.kernels[k](*args)
        self._times[k].append(self.clock() - t0)
        self._probe_left -= 1
        if self._probe_left <= 0:
            serial, parallel = (sorted(ts)[len(ts) // 2] for ts in self._times)
            self.chosen = 0 if serial < parallel else 1
            self._times = ([], [])
            self._probe_left = self.probe_steps
            self._hold_left = self._next_hold
            self._next_hold = self.hold_steps
        return result
