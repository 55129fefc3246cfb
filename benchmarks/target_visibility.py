"""How well the oracle-flown closed loop keeps the target in view, and how often the scene hides it, per scene and seed.

Usage: python benchmarks/target_visibility.py [--scenes chase_car,person_walk,drone_chase] [--seeds 1,2,3]
                                              [--width 160] [--duration S]

Flies each scene with ``--tracker oracle`` (ground-truth boxes drive the
gimbal and the chase) and prints, over the frames flown: the share with the
target's centre in frame, the share with >= 50 % of it visible, the mean
visible fraction, the share less than half visible, the longest stretch
below 10 % visible (s), and the lowest altitude flown (m). ``--seeds`` flies
each scene once per seed (default: the scene's own seed).

Targets: issue 10's for the base scenes (in frame >= 95 % and >= 50 % visible
in >= 90 % of frames); issue 17's for ``occlusion``, which must hide the car
when flown (>= 5 % of frames less than half visible and a stretch >= 0.5 s
below 10 % visible).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import sim  # noqa: E402,F401
from scenes.loader import load_scene  # noqa: E402
from sim.loop.observers import Observer  # noqa: E402
from sim.loop.runner import ClosedLoop, RunOptions  # noqa: E402

IN_FRAME_TARGET = 0.95
VISIBLE_TARGET = 0.90  # share of frames with >= 50 % visible
OCCLUDED_SHARE_TARGET = 0.05  # occlusion: share of frames less than half visible, at least
HIDDEN_STRETCH_TARGET_S = 0.5  # occlusion: longest stretch below 10 % visible, at least, s
HIDDEN_BELOW = 0.1  # "hidden": less visible than this (the closed-loop scores' VISIBLE_MIN)


class _Visibility(Observer):
    """Keeps each frame's visible fraction, in-frame flag and altitude."""

    def __init__(self) -> None:
        self.visible: list[float] = []
        self.in_frame: list[bool] = []
        self.altitude: list[float] = []

    def on_frame(self, row, image, result) -> None:
        self.visible.append(row.visible)
        self.in_frame.append(row.in_frame)
        self.altitude.append(float(row.uav_pos[2]))


def longest_run(mask: np.ndarray) -> int:
    """Length of the longest run of True in ``mask`` (N,), frames."""
    best = run = 0
    for m in mask:
        run = run + 1 if m else 0
        best = max(best, run)
    return best


def visibility_figures(scene: str, width: int, duration: float | None, seed: int | None = None) -> dict:
    """Oracle run of ``scene`` at ``width`` px (4:3); the figures the table prints."""
    over = {"camera.width": width, "camera.height": width * 3 // 4,
            "environment.texture_px": 1024 if width <= 320 else 2048}
    if seed is not None:
        over["seed"] = seed
    cfg = load_scene(scene, over)
    obs = _Visibility()
    rec = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=duration), observer=obs).run()
    vis = np.nan_to_num(np.asarray(obs.visible, float), nan=0.0)
    fps = cfg.rates.camera_hz
    return {"seed": cfg.seed, "frames": len(vis), "in_frame": float(np.mean(obs.in_frame)),
            "visible50": float(np.mean(vis >= 0.5)), "mean_visible": float(np.mean(vis)),
            "occluded": float(np.mean(vis < 0.5)), "hidden_stretch_s": longest_run(vis < HIDDEN_BELOW) / fps,
            "min_altitude": float(np.min(obs.altitude)) if obs.altitude else math.nan, "error": rec.error}


def meets(scene: str, r: dict) -> bool:
    if r["error"]:
        return False
    if scene == "occlusion":
        return r["occluded"] >= OCCLUDED_SHARE_TARGET and r["hidden_stretch_s"] >= HIDDEN_STRETCH_TARGET_S
    return r["in_frame"] >= IN_FRAME_TARGET and r["visible50"] >= VISIBLE_TARGET


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="chase_car,person_walk,drone_chase")
    parser.add_argument("--seeds", default=None, help="comma-separated seeds (default: each scene's own)")
    parser.add_argument("--width", type=int, default=160, help="camera width, px (height 3/4 of it)")
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds (default: each scene's)")
    args = parser.parse_args()
    seeds = [None] if args.seeds is None else [int(s) for s in args.seeds.split(",")]
    print(f"oracle closed loop, camera {args.width}x{args.width * 3 // 4}, "
          f"{'full length' if args.duration is None else f'{args.duration:g} s'}")
    print(f"{'scene':16s} {'seed':>4s} {'frames':>6s} {'in frame':>9s} {'>=50% vis':>10s} {'mean vis':>9s} "
          f"{'<50% vis':>9s} {'<10% run s':>10s} {'min alt m':>9s}  verdict")
    ok_all = True
    for name in args.scenes.split(","):
        for seed in seeds:
            r = visibility_figures(name, args.width, args.duration, seed)
            ok = meets(name, r)
            ok_all &= ok
            print(f"{name:16s} {r['seed']:4d} {r['frames']:6d} {r['in_frame']:9.3f} {r['visible50']:10.3f} "
                  f"{r['mean_visible']:9.3f} {r['occluded']:9.3f} {r['hidden_stretch_s']:10.2f} "
                  f"{r['min_altitude']:9.2f}  {'meets' if ok else 'MISSES'} the target"
                  f"{'  (' + r['error'] + ')' if r['error'] else ''}", flush=True)
    return 0 if ok_all else 1


if __name__ == "__main__":
    sys.exit(main())
