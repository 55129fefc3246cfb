"""Steps per second of the active-tracking environment, where the time goes, and ``uavtrack run``'s fps beside them.

Usage: python benchmarks/env_speed.py [--scene chase_car] [--steps 300] [--rounds 2] [--no-vector]

In one process, alternating rounds of: one env at 128x96 and at 640x480
observations (no tracker, random actions); a 2-env ``AsyncVectorEnv`` at
both sizes (each worker owns its world and renderer); and the runner
(``ClosedLoop`` with the oracle, serial, the scene's 640x480 camera) over as
many frames. Per configuration it prints the median over rounds of steps/s
(env steps: a vector step counts two), steps per CPU second of the process
(one env and the runner: a figure the machine's other load barely moves),
and the median per-step wall time of
the env's parts (``env.timing``: rendering the observation, the ground
truth, the control steps, the physics, and the rest), and the ratio of the
128x96 rendering cost to the 640x480 one. Targets: that ratio < 1/5, and
>= 100 steps/s at 128x96 for one env.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from sim.experiments.machine import speed_context  # noqa: E402
import sim  # noqa: E402,F401
from sim.envs import ENV_ID, ActiveTrackingEnv  # noqa: E402

SIZES = ((128, 96), (640, 480))
PARTS = ("render_ms", "truth_ms", "control_ms", "physics_ms")


def one_env(scene: str, size, steps: int, seed: int) -> tuple[float, float, dict]:
    """Steps per wall second and per CPU second of one env over ``steps`` random steps, and each part's median ms.

    The CPU time is this process's (all its threads, llvmpipe's included): what the steps cost, whatever the
    other processes on the machine take.
    """
    env = ActiveTrackingEnv(scene, obs_size=size, lost_after_s=1e9)  # no early end: always ``steps`` steps
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    parts = {p: [] for p in PARTS + ("other_ms",)}
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        ts = time.perf_counter()
        env.step(rng.uniform(-1, 1, 6).astype(np.float32))
        wall = 1e3 * (time.perf_counter() - ts)
        for p in PARTS:
            parts[p].append(env.timing[p])
        parts["other_ms"].append(wall - sum(env.timing[p] for p in PARTS))
    rate, cpu_rate = steps / (time.perf_counter() - t0), steps / (time.process_time() - c0)
    env.close()
    return rate, cpu_rate, {p: statistics.median(v) for p, v in parts.items()}


def vector_env(scene: str, size, steps: int, seed: int) -> float:
    """Env steps/s of a 2-env AsyncVectorEnv over ``steps`` vector steps (after reset)."""
    import gymnasium

    make = functools.partial(gymnasium.make, f"sim.envs:{ENV_ID}", scene=scene, obs_size=size, lost_after_s=1e9)
    vec = gymnasium.vector.AsyncVectorEnv([make, make], context="spawn")
    try:
        vec.reset(seed=[seed, seed + 1])
        rng = np.random.default_rng(seed)
        t0 = time.perf_counter()
        for _ in range(steps):
            vec.step(rng.uniform(-1, 1, (2, 6)).astype(np.float32))
        return 2 * steps / (time.perf_counter() - t0)
    finally:
        vec.close()


def runner_fps(scene: str, steps: int, seed: int) -> tuple[float, float]:
    """Frames per wall and per CPU second of ``uavtrack run``'s loop with the oracle over ``steps`` frames."""
    from scenes.loader import load_scene
    from sim.loop.runner import ClosedLoop, RunOptions

    cfg = load_scene(scene, {"seed": seed})
    loop = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=steps / cfg.rates.camera_hz))
    c0 = time.process_time()
    rec = loop.run()
    return len(rec) / rec.wall_seconds, len(rec) / (time.process_time() - c0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="chase_car")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--no-vector", action="store_true", help="leave out the 2-env vector")
    args = parser.parse_args()
    print(speed_context(), flush=True)  # before the work: the idle load and the FFT reference
    rates: dict[str, list[float]] = {}
    cpu_rates: dict[str, list[float]] = {}
    parts: dict[str, list[dict]] = {}
    for rnd in range(args.rounds):
        seed = 1 + rnd
        for size in SIZES:
            key = f"one env {size[0]}x{size[1]}"
            rate, cpu_rate, p = one_env(args.scene, size, args.steps, seed)
            rates.setdefault(key, []).append(rate)
            cpu_rates.setdefault(key, []).append(cpu_rate)
            parts.setdefault(key, []).append(p)
            print(f"round {rnd + 1}: {key:22s} {rate:7.1f} steps/s  {cpu_rate:7.1f} per CPU s", flush=True)
        if not args.no_vector:
            for size in SIZES:
                key = f"2-env vector {size[0]}x{size[1]}"
                rates.setdefault(key, []).append(vector_env(args.scene, size, args.steps // 2, seed))
                print(f"round {rnd + 1}: {key:22s} {rates[key][-1]:7.1f} steps/s", flush=True)
        key = "uavtrack run (oracle)"
        rate, cpu_rate = runner_fps(args.scene, args.steps, seed)
        rates.setdefault(key, []).append(rate)
        cpu_rates.setdefault(key, []).append(cpu_rate)
        print(f"round {rnd + 1}: {key:22s} {rate:7.1f} frames/s  {cpu_rate:7.1f} per CPU s", flush=True)
    print(f"\n{args.scene}, {args.steps} steps per configuration, median of {args.rounds} rounds")
    print("| configuration | steps/s | per CPU s | "
          + " | ".join(p.replace("_ms", ", ms") for p in PARTS + ("other_ms",)) + " |")
    print("|---|---|---|" + "---|" * (len(PARTS) + 1))
    for key, vs in rates.items():
        cells = [f"{statistics.median(q[p] for q in parts[key]):.2f}" for p in PARTS + ("other_ms",)] \
            if key in parts else ["-"] * (len(PARTS) + 1)
        cpu = f"{statistics.median(cpu_rates[key]):.1f}" if key in cpu_rates else "-"
        print(f"| {key} | {statistics.median(vs):.1f} | {cpu} | " + " | ".join(cells) + " |")
    small, large = (statistics.median(q["render_ms"] for q in parts[f"one env {w}x{h}"]) for w, h in SIZES)
    print(f"\nrendering 128x96 / 640x480: {small:.2f} / {large:.2f} ms = {small / large:.3f} (target < 0.2)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
