"""Cost of the flight stack's control steps in the closed loop against the frame's physics, per frame.

Usage: python benchmarks/control_cost.py [--ref PATH] [--scenes chase_car,vibration,fast_motion] [--seconds 10]
       [--repeats 3]

Each measurement is a fresh process that flies one scene closed-loop with
the oracle tracker (a 160x120 camera and 256 px textures keep the render
out of the way) and reads the loop's own split of every frame interval
(:meth:`sim.loop.frame_interval.FrameInterval.fly`), clocked in CPU seconds
of the loop's thread (``time.thread_time``, so that the other load of a
shared machine counts less):

- ``control``: reading the vehicle state, the latency queue's measurements
  into ``FlightStack.observe``, ``FlightStack.step`` and setting the
  actuators, for the frame's control steps together;
- ``physics``: moving the movers, the physics steps and the jitter meter's
  camera samples.

The table gives the median over the repeats of each run's mean per frame,
and the ratio control / physics (issue 25 asks for at most 1). The load
average is printed before and after.

With ``--ref PATH`` (another checkout, e.g. ``git worktree add --detach
/tmp/ref <commit>``), the same measurement runs on that checkout's code in
alternation with this one's. Every run also hashes everything the flight
stack put out (every ``Command`` of ``FlightStack.step``: thrusts, gimbal
rates and every telemetry field; every track event), every recorded
``FrameRow`` field but the wall-clock timings, every captured image and the
final state, and the last line says whether the two checkouts flew
bit-identical runs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

from checkout_run import add_checkout_arguments, RunHasher, alternating, checkouts_of, run_in_checkout  # noqa: E402 (benchmarks/ is the script's folder)

_OVERRIDES = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256}
_TIMING_FIELDS = {"render_s", "truth_s", "track_s", "control_s"}


def _measure(scene: str, seconds: float) -> dict:
    """One closed-loop run of ``scene`` with this process's ``sim``: control and physics CPU s per frame, a digest."""
    import dataclasses
    import time
    import types

    import numpy as np

    import sim.loop.frame_interval as frame_interval
    from scenes.loader import load_scene
    from sim.loop.runner import ClosedLoop, RunOptions

    # the loop's own split, on this thread's CPU clock
    frame_interval.time = types.SimpleNamespace(perf_counter=time.thread_time)
    control = []
    hasher = RunHasher(_TIMING_FIELDS, on_row=lambda row: control.append(row.control_s))
    feed = hasher.feed

    cfg = load_scene(scene, _OVERRIDES)
    loop = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=seconds), observer=hasher)
    commands = []
    step = loop.stack.step

    def kept_step(state, dt):
        cmd = step(state, dt)
        commands.append(cmd)  # hashed after the run, so that the hashing stays out of the control time
        return cmd

    loop.stack.step = kept_step
    rec = loop.run()
    for cmd in commands:
        feed(cmd.motor_thrusts)
        feed(cmd.gimbal_rates)
        for f in dataclasses.fields(cmd.telemetry):
            value = getattr(cmd.telemetry, f.name)
            feed(value if isinstance(value, np.ndarray) else repr(value))
    hasher.feed_final_state(loop, rec)
    n = max(len(control), 1)
    return {"scene": scene, "frames": rec.n, "error": rec.error, "steps": len(commands),
            "control_s": sum(control) / n, "physics_s": rec.physics_seconds / n, "digest": hasher.hexdigest()}


def _run(checkout: Path, scene: str, seconds: float) -> dict:
    """:func:`_measure` in a fresh process that imports ``sim`` and ``controllers`` from ``checkout``."""
    return run_in_checkout(__file__, checkout, scene, seconds)


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_checkout_arguments(parser, scenes="chase_car,vibration,fast_motion", seconds=10.0)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(_measure(args.worker, args.seconds)))
        return 0
    if args.repeats < 1 or args.seconds <= 0:
        print("control_cost: --repeats must be >= 1 and --seconds > 0", file=sys.stderr)
        return 2
    # this checkout's machine reference, loaded alone: importing the sim package would set MUJOCO_GL for the workers
    import importlib.util
    where = Path(__file__).resolve().parents[1] / "sim" / "experiments" / "machine.py"
    machine_spec = importlib.util.spec_from_file_location("_machine_reference", where)
    machine = importlib.util.module_from_spec(machine_spec)
    machine_spec.loader.exec_module(machine)
    print(machine.speed_context(), flush=True)  # before the work: the idle load and the FFT reference
    checkouts = checkouts_of(args.ref, "sim/loop/frame_interval.py", "control_cost")
    if checkouts is None:
        return 2
    scenes = args.scenes.split(",")
    print(f"load average before: {_load()}", flush=True)
    results: dict[tuple[str, str], list[dict]] = {(c, s): [] for c in checkouts for s in scenes}
    try:
        for rep, scene, name in alternating(checkouts, scenes, args.repeats):
            r = _run(checkouts[name], scene, args.seconds)
            results[name, scene].append(r)
            print(f"  {name:4s} {scene:12s} rep {rep}: control {1e3 * r['control_s']:.3f} ms/frame, "
                  f"physics {1e3 * r['physics_s']:.3f} ms/frame ({r['frames']} frames, {r['steps']} steps"
                  + (f", {r['error']}" if r["error"] else "") + ")", flush=True)
    except RuntimeError as exc:
        print(f"control_cost: {exc}", file=sys.stderr)
        return 2
    med = lambda rs, k: statistics.median(r[k] for r in rs)  # noqa: E731
    print(f"\nmedians over {args.repeats} runs of {args.seconds:g} s (each run: its mean per frame, thread CPU time); "
          f"load average after: {_load()}")
    print(f"{'scene':12s} {'code':4s} {'control ms/frame':>16s} {'physics ms/frame':>16s} {'control/physics':>15s}")
    for scene in scenes:
        for name in checkouts:
            rs = results[name, scene]
            c, p = med(rs, "control_s"), med(rs, "physics_s")
            print(f"{scene:12s} {name:4s} {1e3 * c:16.3f} {1e3 * p:16.3f} {c / p:15.2f}")
        if "ref" in checkouts:
            ratio = med(results["ref", scene], "control_s") / med(results["this", scene], "control_s")
            print(f"{scene:12s} ref/this control per frame: {ratio:.2f}x")
    if "ref" in checkouts:
        same = all(len({r["digest"] for c in checkouts for r in results[c, s]}) == 1 for s in scenes)
        print("flight stack outputs and runs bit-identical between the checkouts (commands, telemetry, events, "
              "frames, images, final state): " + ("yes" if same else "NO"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
