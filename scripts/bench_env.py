"""Environment speed against Gymnasium's CartPole, measured in the same run.

1. single env, unwrapped: steps/s of FSLapEnv against CartPole-v1 (unwrapped);
2. batched env, 1024 cars: env-steps/s of FSLapVectorEnv against Gymnasium's
   CartPoleVectorEnv with 1024 envs (vector_entry_point), from the line (constant pedal) and
   with random starts (random pedals: the cars end and reset at random times, as in training);
3. one ``rgb_array`` frame (ms);
4. with ``--sizes 16,64,256,1024,4096``: the batched ratios (from the line, random starts) at each
   batch size instead (``--num-envs`` is then unused; 150 steps a round, 30 with ``--quick``).
   FSLap's step costs a little fixed time and more per car than CartPole's; CartPoleVectorEnv's
   NumPy calls cost more fixed time and less per env, so the ratio falls as the batch grows.

Each figure is the median of ``--repeats`` rounds (this machine is shared and noisy);
within a round the two envs run back to back, in turns first, and the ratio is the
median of the per-round ratios (their range is shown too).

``--kernel serial`` (or ``parallel``) makes the batched envs run that step kernel every step
instead of the one ``sim.choice.KernelChoice`` picks (``auto``, the default, what users get; batches
under ``step.PARALLEL_MIN_CARS`` = 512 cars always run the serial kernel): the serial kernel's ratio
is the one-core figure, and it does not move with the second core's speed, which on a shared host
changes in spells of seconds.

    python scripts/bench_env.py [--quick] [--repeats 9] [--num-envs 1024] [--sizes 16,64,256,1024]
                                [--kernel auto|serial|parallel]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import fs_lap_env  # noqa: F401  (registers FSLap-v0)
from fs_lap_env.envs.lap import FSLapEnv
from fs_lap_env.envs.vector import FSLapVectorEnv


def steps_per_s_single(env, action_fn, n: int) -> float:
    env.reset(seed=0)
    t = time.perf_counter()
    for i in range(n):
        _, _, term, trunc, _ = env.step(action_fn(i))
        if term or trunc:
            env.reset()
    return n / (time.perf_counter() - t)


def steps_per_s_vector(env, actions, n: int) -> float:
    env.reset(seed=0)
    env.step(actions)
    t = time.perf_counter()
    for _ in range(n):
        env.step(actions)
    return n * env.num_envs / (time.perf_counter() - t)


def force_kernel(env, kernel: str) -> None:
    """Make the vector env ``env`` run the ``kernel`` step kernel ("serial" or "parallel") every step
    (the engine's ``KernelChoice`` then weighs that kernel against itself); "auto" leaves it be."""
    if kernel == "auto":
        return
    choice = env.unwrapped.engine._kernel_choice
    chosen = choice.kernels[0 if kernel == "serial" else 1]
    choice.kernels = (chosen, chosen)


def pair(first_ours, run_ours, run_base):
    """(ours, base) run back to back, ``first_ours`` deciding which goes first."""
    if first_ours:
        a = run_ours()
        return a, run_base()
    b = run_base()
    return run_ours(), b


def batch_sizes(sizes: list[int], repeats: int, n_steps: int, kernel: str) -> None:
    """The batched ratios against CartPoleVectorEnv at each batch size (alternating rounds)."""
    forced = "" if kernel == "auto" else f"; the {kernel} kernel from 512 envs on (fewer: serial)"
    print(f"ratio to CartPoleVectorEnv of the same size, median (range) of alternating rounds{forced}")
    print(f"{'envs':>6} {'from the line':>22} {'random starts':>22}")
    for n in sizes:
        cv = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
        fv = gym.make_vec("FSLap-v0", num_envs=n, vectorization_mode="vector_entry_point")
        fr = gym.make_vec("FSLap-v0", num_envs=n, vectorization_mode="vector_entry_point", random_start=True)
        force_kernel(fv, kernel)
        force_kernel(fr, kernel)
        line_actions = np.full((n, 1), 0.3, dtype=np.float32)
        random_pedals = np.random.default_rng(0).uniform(-0.5, 1.0, (n, 1)).astype(np.float32)
        cart_actions = np.ones(n, dtype=np.int64)
        steps_per_s_vector(fv, line_actions, 3)
        steps_per_s_vector(fr, random_pedals, 3)
        cells = []
        for env, actions in ((fv, line_actions), (fr, random_pedals)):
            pairs = [pair(r % 2 == 0, lambda: steps_per_s_vector(env, actions, n_steps),
                          lambda: steps_per_s_vector(cv, cart_actions, n_steps)) for r in range(repeats)]
            ratios = [a / b for a, b in pairs]
            cells.append(f"{np.median(ratios):.2f} ({min(ratios):.2f}-{max(ratios):.2f})")
        print(f"{n:>6} {cells[0]:>22} {cells[1]:>22}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short run")
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--num-envs", type=int, default=1024)
    ap.add_argument("--sizes", default="", help="comma-separated batch sizes: the batched ratios at each")
    ap.add_argument("--kernel", choices=("auto", "serial", "parallel"), default="auto",
                    help="the batched envs' step kernel: KernelChoice's pick (auto) or always this one")
    args = ap.parse_args()
    if args.sizes:
        sizes = [int(x) for x in args.sizes.split(",")]
        batch_sizes(sizes, 2 if args.quick else args.repeats, 30 if args.quick else 150, args.kernel)
        return
    n_single = 5_000 if args.quick else 30_000
    n_vec = 50 if args.quick else 300
    repeats = 2 if args.quick else args.repeats

    ours = FSLapEnv()
    cart = gym.make("CartPole-v1").unwrapped
    pedal = np.array([0.3], dtype=np.float32)
    cv = gym.make_vec("CartPole-v1", num_envs=args.num_envs, vectorization_mode="vector_entry_point")
    fv = gym.make_vec("FSLap-v0", num_envs=args.num_envs, vectorization_mode="vector_entry_point")
    assert isinstance(fv.unwrapped if hasattr(fv, "unwrapped") else fv, FSLapVectorEnv)
    fr = gym.make_vec("FSLap-v0", num_envs=args.num_envs, vectorization_mode="vector_entry_point",
                      random_start=True)
    force_kernel(fv, args.kernel)
    force_kernel(fr, args.kernel)
    random_pedals = np.random.default_rng(0).uniform(-0.5, 1.0, (args.num_envs, 1)).astype(np.float32)
    cart_actions = np.ones(args.num_envs, dtype=np.int64)
    lap_actions = np.full((args.num_envs, 1), 0.3, dtype=np.float32)
    steps_per_s_single(ours, lambda i: pedal, 200)  # compile and warm up
    steps_per_s_vector(fv, lap_actions, 3)
    steps_per_s_vector(fr, random_pedals, 3)

    single, vector, vector_random = [], [], []
    for r in range(repeats):
        single.append(pair(r % 2 == 0, lambda: steps_per_s_single(ours, lambda i: pedal, n_single),
                           lambda: steps_per_s_single(cart, lambda i: i & 1, n_single)))
        vector.append(pair(r % 2 == 0, lambda: steps_per_s_vector(fv, lap_actions, n_vec),
                           lambda: steps_per_s_vector(cv, cart_actions, n_vec)))
        vector_random.append(pair(r % 2 == 0, lambda: steps_per_s_vector(fr, random_pedals, n_vec),
                                  lambda: steps_per_s_vector(cv, cart_actions, n_vec)))

    def report(name, pairs):
        ours_, base = np.median([p[0] for p in pairs]), np.median([p[1] for p in pairs])
        ratios = [p[0] / p[1] for p in pairs]
        spread = f"{min(ratios):.2f}-{max(ratios):.2f}"
        print(f"{name:<38} {ours_:>14,.0f} {base:>14,.0f} {np.median(ratios):>8.2f} {spread:>12}")

    print(f"{'':<38} {'FSLap steps/s':>14} {'CartPole':>14} {'ratio':>8} {'range':>12}")
    report("single env, unwrapped", single)
    kernel = "" if args.kernel == "auto" else f", {args.kernel} kernel"
    report(f"batched, {args.num_envs} envs (vector_entry_point){kernel}", vector)
    report(f"batched, {args.num_envs} envs, random starts{kernel}", vector_random)

    frame_env = FSLapEnv(render_mode="rgb_array")
    frame_env.reset(seed=0)
    for _ in range(50):
        frame_env.step(pedal)
    frame_env.render()
    n_frames = 10 if args.quick else 40
    t = time.perf_counter()
    for _ in range(n_frames):
        frame_env.step(pedal)
        frame = frame_env.render()
    ms = (time.perf_counter() - t) / n_frames * 1e3
    print(f"rgb_array frame {frame.shape[1]}x{frame.shape[0]}: {ms:.1f} ms per frame (step + render)")


if __name__ == "__main__":
    main()
