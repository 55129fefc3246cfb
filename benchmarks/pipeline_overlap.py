"""Per-frame wall time of render + track, serial in one process against tracking in a second process.

Usage: python benchmarks/pipeline_overlap.py [--scene chase_car] [--tracker cpcf] [--frames 40] [--rounds 4]
                                             [--width 640 --height 480] [--no-truth]

Renders the scene's gimbal camera with the real sim camera, the vehicle posed
at the standoff behind the target, and measures three ways of handling frame k:

- serial:     render k (+ ground truth), track k in this process;
- pipelined:  render k (+ ground truth) while the child process tracks k-1,
              then submit k and collect k-1 (the loop's one-frame latency);
- round trip: submit k to the child and collect it at once, to isolate the
              inter-process cost (shared-memory copy, pipe messages, the
              result's pickling) from the tracker's own time.

The modes alternate by round over the same frames, each round re-initializing
its tracker on frame 0; medians exclude the initialization frames. It also
checks that the three modes gave bit-identical boxes, scores and maps, and
reports the child's start-up: it is started before the world is built, and the
time the caller still had to wait for it afterwards is printed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import sim  # noqa: E402,F401  (sets MUJOCO_GL before mujoco loads)
from sim.loop.seam import InlineTracker  # noqa: E402
from sim.loop.tracker_process import TrackerProcess  # noqa: E402
from sim.loop.warm_up import warm_up_tracker  # noqa: E402

# MuJoCo and the world are imported in main(): the spawned child imports this file as its __main__ and
# needs none of them.

MAPS = ("response", "shifted_response", "consistency_map")


def _same(a, b) -> bool:
    if a.box != b.box or not (a.score == b.score or (np.isnan(a.score) and np.isnan(b.score))):
        return False
    for name in MAPS:
        x, y = getattr(a, name), getattr(b, name)
        if (x is None) != (y is None) or (x is not None and not np.array_equal(x, y)):
            return False
    return True


def _cpu_seconds(pid: int | None) -> float:
    """User + system CPU seconds of process ``pid`` so far (0 for None), from /proc."""
    if pid is None:
        return 0.0
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Stats:
    """Per-frame seconds of one mode, initialization frames excluded."""

    def __init__(self) -> None:
        self.frame: list[float] = []  # whole iteration: pose, render, truth, submit, collect
        self.render: list[float] = []
        self.truth: list[float] = []
        self.track: list[float] = []  # the tracker's own compute time (in whichever process ran it)
        self.wait: list[float] = []  # submit + collect as the caller sees them
        self.frames = 0  # frames run, all of them
        self.cpu_parent = 0.0  # CPU seconds of this process (all its threads: llvmpipe renders on several)
        self.cpu_child = 0.0  # CPU seconds of the tracker process

    def cpu_ms(self, who: str) -> float:
        return 1e3 * getattr(self, f"cpu_{who}") / self.frames

    def median_ms(self, name: str) -> float:
        return 1e3 * float(np.median(getattr(self, name)))


class Bench:
    def __init__(self, world, camera, truth, n_frames: int, with_truth: bool) -> None:
        from sim.world import place_behind_target

        self.world, self.camera, self.truth = world, camera, truth
        self.n_frames, self.with_truth = n_frames, with_truth
        self.bgr = np.empty((camera.buffer.shape[0], camera.buffer.shape[1], 3), np.uint8)
        self.place = place_behind_target
        place_behind_target(world, 0.0)
        pos, rot = world.camera_pose()
        self.init_box = tuple(float(v) for v in truth.measure(world.data, pos, rot, world.target_state(0.0)).box)

    def capture(self, k: int) -> tuple[float, float]:
        """Pose frame k, render it into ``self.bgr`` and (optionally) measure its ground truth, as the loop does.

        Returns render and truth seconds.
        """
        t = k / self.world.cfg.rates.camera_hz
        self.place(self.world, t)
        t0 = time.perf_counter()
        cv2.cvtColor(self.camera.render(self.world.data), cv2.COLOR_RGB2BGR, dst=self.bgr)
        t1 = time.perf_counter()
        if self.with_truth:
            pos, rot = self.world.camera_pose()
            self.truth.measure(self.world.data, pos, rot, self.world.target_state(t))
        return t1 - t0, time.perf_counter() - t1

    def run(self, seam, depth: int, stats: Stats) -> list:
        """Frames 0..n-1 through ``seam``, collecting frame k - depth at frame k; returns the results in order."""
        results = []
        child = getattr(seam, "pid", None)
        cpu0, child0 = time.process_time(), _cpu_seconds(child)
        for k in range(self.n_frames):
            t0 = time.perf_counter()
            render_s, truth_s = self.capture(k)
            t1 = time.perf_counter()
            seam.submit(k, self.bgr, self.init_box if k == 0 else None)
            if k >= depth:
                result, track_s = seam.collect()
                results.append(result)
            t2 = time.perf_counter()
            if k > depth:  # neither this frame nor the collected one is an initialization
                stats.frame.append(t2 - t0)
                stats.render.append(render_s)
                stats.truth.append(truth_s)
                stats.track.append(track_s)
                stats.wait.append(t2 - t1)
        results += [seam.collect()[0] for _ in range(depth)]
        stats.frames += self.n_frames
        stats.cpu_parent += time.process_time() - cpu0
        stats.cpu_child += _cpu_seconds(child) - child0
        return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="chase_car")
    parser.add_argument("--tracker", default="cpcf")
    parser.add_argument("--frames", type=int, default=40, help="frames per round and mode")
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--no-truth", action="store_true", help="render only; skip the ground-truth pass per frame")
    args = parser.parse_args()
    from scenes.loader import load_scene
    from sim.sensors.camera import CameraRenderer, check_gl, intrinsics_of
    from sim.sensors.truth import GroundTruth
    from sim.world import World

    if args.frames < 3 or args.rounds < 1:
        parser.error("--frames must be >= 3 and --rounds >= 1")

    cfg = load_scene(args.scene, {"camera.width": args.width, "camera.height": args.height})
    t_start = time.perf_counter()
    proc = TrackerProcess(args.tracker, (args.height, args.width, 3))  # starts now, builds its tracker meanwhile
    try:
        world = World(cfg)
        K = intrinsics_of(cfg)
        check_gl(world.model, K.width, K.height)
        camera = CameraRenderer.for_world(world, K.width, K.height)
        truth = GroundTruth(world.model, world.target_body, world.target_geoms, world.truth_camera_id, K)
        world_s = time.perf_counter() - t_start
        proc.wait_ready()
        start = proc.startup
        print(f"{cfg.name}, {args.tracker}, {K.width}x{K.height}, "
              f"{args.frames} frames x {args.rounds} rounds per mode, ground truth {'off' if args.no_truth else 'on'}")
        print(f"child start-up {start['ready_s']:.2f} s (spawn+imports {start['spawn_s']:.2f}, tracker "
              f"{start['construct_s']:.2f}, JIT warm-up {start['warm_up_s']:.2f}), started before the world build "
              f"({world_s:.2f} s); the caller then waited {proc.startup_wait_s:.2f} s")

        inline = InlineTracker.create(args.tracker)
        warm_up_tracker(args.tracker, (K.height, K.width, 3))  # the same JIT warm-up the child had
        bench = Bench(world, camera, truth, args.frames, not args.no_truth)
        copy_s = []
        slot = np.ndarray(bench.bgr.shape, np.uint8, buffer=proc._segments[0].buf)
        for _ in range(200):
            t0 = time.perf_counter()
            np.copyto(slot, bench.bgr)
            copy_s.append(time.perf_counter() - t0)
        del slot

        modes = {"serial": Stats(), "pipelined": Stats(), "round trip": Stats()}
        identical = True
        for _ in range(args.rounds):
            a = bench.run(inline, 0, modes["serial"])
            b = bench.run(proc, 1, modes["pipelined"])
            c = bench.run(proc, 0, modes["round trip"])
            identical &= len(a) == len(b) == len(c) and all(_same(x, y) and _same(x, z) for x, y, z in zip(a, b, c))
        print(f"{'median ms':14s}{'frame':>8s}{'render':>8s}{'truth':>8s}{'track':>8s}{'submit+collect':>16s}")
        for name, st in modes.items():
            print(f"{name:14s}" + "".join(f"{st.median_ms(f):8.1f}" for f in ("frame", "render", "truth", "track"))
                  + f"{st.median_ms('wait'):16.1f}")
        ser, pip, trip = modes["serial"], modes["pipelined"], modes["round trip"]
        beyond = 1e3 * float(np.median(np.asarray(trip.wait) - np.asarray(trip.track)))
        produce = ser.median_ms("render") + ser.median_ms("truth")
        bound = ser.median_ms("frame") / max(ser.median_ms("frame") - ser.median_ms("track"), ser.median_ms("track"))
        print(f"speed-up of pipelined over serial: {ser.median_ms('frame') / pip.median_ms('frame'):4.2f}x "
              f"(ideal with two free cores: {bound:4.2f}x; render + truth alone {produce:.1f} ms)")
        print(f"CPU per frame (all frames, ms): serial {ser.cpu_ms('parent'):.1f}; pipelined: this process "
              f"{pip.cpu_ms('parent'):.1f}, tracker process {pip.cpu_ms('child'):.1f} -> on two otherwise idle cores "
              f"about {ser.cpu_ms('parent') / max(pip.cpu_ms('parent'), pip.cpu_ms('child')):4.2f}x")
        print(f"IPC per frame at {K.width}x{K.height}: "
              f"copy into shared memory {1e3 * float(np.median(copy_s)):5.3f} ms; "
              f"submit + collect beyond the tracker's own time {beyond:5.2f} ms (round trip, median)")
        print(f"results of serial, pipelined and round-trip runs bit-identical: {'yes' if identical else 'NO'}")
        camera.close()
        truth.close()
        return 0 if identical else 1
    finally:
        proc.close()


if __name__ == "__main__":
    sys.exit(main())
