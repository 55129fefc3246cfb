"""Render cost of the tiled, frustum-culled town against the town drawn whole, on the same flown frames.

Usage: python benchmarks/render_cull.py [--scenes chase_car,occlusion,vibration] [--seconds 20] [--frames 60]
       [--repeats 3]

For each scene: flies it closed loop with the oracle tracker for
``--seconds`` (``camera.cull = true``, the default), keeping the state
(vehicle, gimbal, mocap poses, time) at ``--frames`` of the camera's renders
spread over the flight. Then, in this process, it builds the same scene with
``camera.cull = false`` (one merged mesh per material, everything drawn: the
drawing before tiles) and renders each kept state both ways (the movers'
animation replayed at its time), alternating, ``--repeats`` times. Prints per
scene the median colour-pass time each way (wall, and the CPU time of all the
renderer's threads, which varies less on a shared machine; ms) and their
ratios (target: culled / whole <= 0.5 at 640x480), the drawn geoms, and the
median and lowest PSNR between the two pictures of the same state (target:
median >= 45 dB). The load average is printed first.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import sim  # noqa: E402,F401
import mujoco  # noqa: E402
from scenes.loader import load_scene  # noqa: E402
from sim.experiments.machine import speed_context  # noqa: E402
from sim.loop.runner import ClosedLoop, RunOptions  # noqa: E402
from sim.sensors.camera import CameraRenderer  # noqa: E402
from sim.world import World  # noqa: E402

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION  # qpos, qvel, actuators, mocap poses, time


class _Recorder:
    """Stands in for the loop's camera renderer: renders as it would, keeping the state of chosen exposures."""

    def __init__(self, renderer: CameraRenderer, model: mujoco.MjModel, keep: set[int]) -> None:
        self.renderer, self.model, self.keep = renderer, model, keep
        self.states: list[np.ndarray] = []
        self.calls = 0
        self.buffer = renderer.buffer

    def render(self, data: mujoco.MjData) -> np.ndarray:
        if self.calls in self.keep:
            state = np.empty(mujoco.mj_stateSize(self.model, _STATE))
            mujoco.mj_getState(self.model, data, state, _STATE)
            self.states.append((float(data.time), state))
        self.calls += 1
        return self.renderer.render(data)

    def close(self) -> None:
        self.renderer.close()


def flown_states(scene: str, seconds: float, frames: int) -> list[tuple[float, np.ndarray]]:
    """(sim time s, integration state) at ``frames`` of the camera's renders in an oracle-flown run, spread evenly."""
    cfg = load_scene(scene)
    n = int(round(seconds * cfg.rates.camera_hz))
    keep = set(np.linspace(0, n - 1, frames).round().astype(int).tolist())
    loop = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=seconds))
    rec = _Recorder(loop.capture.renderer, loop.world.model, keep)
    loop.capture.renderer = rec
    loop.run()
    return rec.states


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def compare(scene: str, states: list[np.ndarray], repeats: int) -> dict:
    ways = {}
    for cull in (True, False):
        cfg = load_scene(scene, {"camera.cull": cull})
        world = World(cfg)
        cam = CameraRenderer.for_world(world, cfg.camera.width, cfg.camera.height)
        ways[cull] = (world, cam)
    times, cpu = {True: [], False: []}, {True: [], False: []}
    drawn = {True: [], False: []}
    pictures = {True: [], False: []}
    for rep in range(repeats):
        for t, state in states:
            for cull in ((True, False) if rep % 2 == 0 else (False, True)):
                world, cam = ways[cull]
                world.update_kinematics(t)  # the movers' animation in the model (limbs, shadow outlines)
                mujoco.mj_setState(world.model, world.data, state, _STATE)  # the vehicle, gimbal and mocap poses
                mujoco.mj_forward(world.model, world.data)
                c0, t0 = time.process_time(), time.perf_counter()
                img = cam.render(world.data)
                times[cull].append(time.perf_counter() - t0)
                cpu[cull].append(time.process_time() - c0)
                if rep == 0:
                    pictures[cull].append(img.copy())
                    drawn[cull].append(cam.renderer.scene.ngeom)
    for _, cam in ways.values():
        cam.close()
    scores = [psnr(a, b) for a, b in zip(pictures[True], pictures[False])]
    culled, whole = statistics.median(times[True]), statistics.median(times[False])
    culled_cpu, whole_cpu = statistics.median(cpu[True]), statistics.median(cpu[False])
    return {"scene": scene, "culled_ms": 1e3 * culled, "whole_ms": 1e3 * whole, "ratio": culled / whole,
            "culled_cpu_ms": 1e3 * culled_cpu, "whole_cpu_ms": 1e3 * whole_cpu, "cpu_ratio": culled_cpu / whole_cpu,
            "drawn_culled": statistics.median(drawn[True]), "drawn_whole": statistics.median(drawn[False]),
            "psnr_median": statistics.median(scores), "psnr_min": min(scores),
            "identical": sum(s == float("inf") for s in scores), "frames": len(scores)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="chase_car,occlusion,vibration")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(speed_context(), flush=True)  # before the work: the idle load and the FFT reference
    print("| scene | culled ms | whole ms | culled / whole | CPU culled ms | CPU whole ms | CPU culled / whole | "
          "geoms drawn (culled, whole) | PSNR median dB | PSNR lowest dB | identical frames |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    ok = True
    for scene in args.scenes.split(","):
        r = compare(scene, flown_states(scene, args.seconds, args.frames), args.repeats)
        ok &= r["ratio"] <= 0.5 and r["psnr_median"] >= 45
        print(f"| `{scene}` | {r['culled_ms']:.2f} | {r['whole_ms']:.2f} | {r['ratio']:.3f} | "
              f"{r['culled_cpu_ms']:.2f} | {r['whole_cpu_ms']:.2f} | {r['cpu_ratio']:.3f} | "
              f"{r['drawn_culled']:.0f}, {r['drawn_whole']:.0f} | {r['psnr_median']:.1f} | {r['psnr_min']:.1f} | "
              f"{r['identical']}/{r['frames']} |", flush=True)
    print(f"targets (culled / whole <= 0.5, median PSNR >= 45 dB): {'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
