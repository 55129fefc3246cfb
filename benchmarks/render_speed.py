"""Off-screen render speed of a scene at three resolutions, optionally against a peer checkout in the same run.

Usage: python benchmarks/render_speed.py [--scene chase_car] [--frames 40] [--shadows baked] [--peer /work/main]

Prints median ms and fps per resolution for the colour pass (wall time, and
the CPU time of all the renderer's threads, which varies less on a loaded
machine), the truth
measurement (its segmentation pass included) and the number of geoms the
camera draws (llvmpipe pays a fixed cost per drawn geom). With ``--peer``,
the same measurement runs in a subprocess on another checkout of uavtrack
(for example the tree before World v2) right after each of ours, and the
ratio ours/peer is printed: both share the machine's load at that moment.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

RESOLUTIONS = ((320, 240), (640, 480), (1280, 720))


def measure(scene: str, w: int, h: int, frames: int, shadows: str | None) -> dict:
    """Median colour and truth times (s) and drawn geoms for one resolution, in this process's checkout."""
    import sim  # noqa: F401
    from scenes.loader import load_scene
    from sim.sensors.camera import CameraRenderer, Intrinsics
    from sim.sensors.truth import GroundTruth
    from sim.world import World, place_behind_target

    over = {"camera.width": w, "camera.height": h}
    if shadows:
        over["environment.shadows"] = shadows
    cfg = load_scene(scene, over)
    t_build = time.perf_counter()
    world = World(cfg)
    t_build = time.perf_counter() - t_build
    cam = CameraRenderer.for_world(world, w, h)
    truth = GroundTruth(world.model, world.target_body, world.target_geoms, world.truth_camera_id,
                        Intrinsics.from_fov(w, h, cfg.camera.hfov_deg))
    colour, cpu, seg, drawn = [], [], [], []
    for k in range(frames + 3):
        place_behind_target(world, 0.5 * k)
        c0 = time.process_time()
        t0 = time.perf_counter()
        cam.render(world.data)
        t1 = time.perf_counter()
        c1 = time.process_time()
        pos, rot = world.camera_pose()
        truth.measure(world.data, pos, rot, world.target_state())
        t2 = time.perf_counter()
        if k >= 3:
            colour.append(t1 - t0)
            cpu.append(c1 - c0)
            seg.append(t2 - t1)
            drawn.append(cam.renderer.scene.ngeom)
    cam.close()
    truth.close()
    return {"colour": float(np.median(colour)), "cpu": float(np.median(cpu)), "truth": float(np.median(seg)), "drawn": int(np.median(drawn)),
            "ngeom": int(world.model.ngeom), "build": t_build, "shadows": cfg.environment.shadows}


def _peer(path: Path, scene: str, w: int, h: int, frames: int, shadows: str | None) -> dict:
    """Run :func:`measure` in a subprocess that imports the peer checkout's packages."""
    env = dict(os.environ, PYTHONPATH=str(path))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--scene", scene, "--frames", str(frames), "--json", f"{w}x{h}"]
    if shadows:
        cmd += ["--shadows", shadows]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=str(path), timeout=1800)
    if out.returncode != 0:
        raise RuntimeError(f"peer at {path} failed: {out.stderr.strip().splitlines()[-1] if out.stderr else out.returncode}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="chase_car")
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--shadows", default=None, help="override environment.shadows (baked, mapped, off)")
    parser.add_argument("--peer", type=Path, default=None, help="another uavtrack checkout to time in the same run")
    parser.add_argument("--json", default=None, help=argparse.SUPPRESS)  # WxH: one measurement as JSON (peer mode)
    args = parser.parse_args()
    if args.json:  # imports whatever PYTHONPATH points at
        w, h = (int(v) for v in args.json.split("x"))
        print(json.dumps(measure(args.scene, w, h, args.frames, args.shadows)))
        return 0
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    print(f"scene {args.scene}, {args.frames} frames per resolution, median over frames (ms)")
    for w, h in RESOLUTIONS:
        ours = measure(args.scene, w, h, args.frames, args.shadows)
        line = (f"{w:5d}x{h:<4d} colour {1e3 * ours['colour']:6.1f} ms ({1 / ours['colour']:6.1f} fps, "
                f"CPU {1e3 * ours['cpu']:5.1f} ms)  "
                f"truth {1e3 * ours['truth']:5.1f} ms  drawn geoms {ours['drawn']:3d} of {ours['ngeom']:3d}  "
                f"build {ours['build']:.1f} s  shadows={ours['shadows']}")
        print(line, flush=True)
        if args.peer:
            peer = _peer(args.peer.resolve(), args.scene, w, h, args.frames, args.shadows)
            print(f"{'peer':>10s} colour {1e3 * peer['colour']:6.1f} ms ({1 / peer['colour']:6.1f} fps, "
                  f"CPU {1e3 * peer['cpu']:5.1f} ms)  "
                  f"truth {1e3 * peer['truth']:5.1f} ms  drawn geoms {peer['drawn']:3d} of {peer['ngeom']:3d}  "
                  f"build {peer['build']:.1f} s   ours/peer colour {ours['colour'] / peer['colour']:.2f} "
                  f"(CPU {ours['cpu'] / peer['cpu']:.2f})  "
                  f"truth {ours['truth'] / peer['truth']:.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
