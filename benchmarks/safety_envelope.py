"""No flight on garbage: the lowest altitude and any crash over the stress scenes, every tracker, seeds 1-3.

Usage: python benchmarks/safety_envelope.py [--trackers cpcf,srdcf,mil,oracle] [--seeds 1,2,3] [--duration 10]

Runs ``vibration`` at ``disturbances.imbalance_gmm = 400`` and
``orbit_viewpoint`` at ``flight.chase.orbit_rate_dps = 36`` with each tracker
and seed, and prints each run's lowest altitude, its error (a crash is
``SimulationDiverged``), losses and in-frame ratio. Target: no crash, never
below 4 m.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import sim  # noqa: E402,F401
from scenes.loader import load_scene  # noqa: E402
from sim.loop.observers import Observer  # noqa: E402
from sim.loop.runner import ClosedLoop, RunOptions  # noqa: E402
from tracker.registry import available_trackers  # noqa: E402

CASES = (("vibration", {"disturbances.imbalance_gmm": 400.0}), ("orbit_viewpoint", {"flight.chase.orbit_rate_dps": 36.0}))
FLOOR_M = 4.0


class _Lowest(Observer):
    def __init__(self) -> None:
        self.min_z = float("inf")

    def on_frame(self, row, image, result) -> None:
        self.min_z = min(self.min_z, float(row.uav_pos[2]))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trackers", default=",".join(t for t in ("cpcf", "cpcf_paper", "srdcf", "kcf", "csrt_opencv",
                                                                   "kcf_opencv", "mil", "nanotrack") if t in available_trackers()) + ",oracle")
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--scenes", default=",".join(c[0] for c in CASES))
    args = parser.parse_args()
    bad = 0
    lowest = float("inf")
    print(f"{'scene':16s} {'tracker':10s} {'seed':>4s} {'min z m':>8s} {'losses':>6s} {'in-frame':>8s}  error", flush=True)
    for scene, over in CASES:
        if scene not in args.scenes.split(","):
            continue
        for tracker in args.trackers.split(","):
            for seed in (int(s) for s in args.seeds.split(",")):
                cfg = load_scene(scene, {**over, "seed": seed})
                probe = _Lowest()
                rec = ClosedLoop(cfg, RunOptions(tracker=tracker, duration_s=args.duration), observer=probe).run()
                s = rec.summary()["closed_loop"]
                fail = rec.error is not None or probe.min_z < FLOOR_M
                bad += fail
                lowest = min(lowest, probe.min_z)
                print(f"{scene:16s} {tracker:10s} {seed:4d} {probe.min_z:8.2f} {s['track_losses']:6d} "
                      f"{s['in_frame_ratio']:8.3f}  {rec.error or ''}{'  <-- FAIL' if fail else ''}", flush=True)
    print(f"\nlowest altitude {lowest:.2f} m; {bad} run(s) crashed or went below {FLOOR_M} m")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
