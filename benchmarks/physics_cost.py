"""Cost of the physics in the closed loop, per physics step and per frame, against bare ``mujoco.mj_step``.

Usage: python benchmarks/physics_cost.py [--ref PATH] [--scenes vibration,chase_car] [--seconds 4] [--repeats 3]

Each measurement is a fresh process that flies one scene closed-loop with
the oracle tracker (a 160x120 camera and 256 px textures keep the render
out of the way; the physics is the scene's) and times, per frame, in CPU
seconds of the loop's thread (``time.thread_time``, so that the other load
of a shared machine does not count):

- ``physics``: what the run's ``physics_seconds`` counts, i.e. the kinematic
  update of the movers, ``World.step`` and the per-step camera samples for
  the jitter meter, per frame and per physics step;
- ``World.step``: the ``World.step`` calls alone, per physics step;
- bare ``mj_step``: after each frame, ``mujoco.mj_step`` on a copy of the
  state (same controls and applied forces), one control step's worth of
  steps, per step.

With ``--ref PATH`` (another checkout, e.g. ``git worktree add --detach
/tmp/ref <commit>``), the same measurement runs on that checkout's code
in alternation with this one's (so drift in machine load hits both), and
the table gives both and their ratio. Every run also hashes everything
it recorded (every ``FrameRow`` field but the wall-clock timings, every
captured image, the final state, the jitter), and the last line says
whether the two checkouts produced bit-identical runs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

from checkout_run import add_checkout_arguments, RunHasher, alternating, checkouts_of, run_in_checkout  # noqa: E402 (benchmarks/ is the script's folder)

_OVERRIDES = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256}
_TIMING_FIELDS = {"render_s", "truth_s", "track_s", "control_s"}


def _measure(scene: str, seconds: float) -> dict:
    """One closed-loop run of ``scene`` with this process's ``sim``; the timings (s) and a digest of its results."""
    import time

    import mujoco

    from scenes.loader import load_scene
    from sim.loop.runner import ClosedLoop, RunOptions

    hasher = RunHasher(_TIMING_FIELDS)

    cfg = load_scene(scene, _OVERRIDES)
    loop = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=seconds), observer=hasher)
    world = loop.world
    n_sub = cfg.rates.physics_hz // cfg.rates.control_hz
    frame_physics, step_times, bare = [], [], []
    spent = [0.0]  # physics CPU seconds of the current frame
    scratch = mujoco.MjData(world.model)
    clock = time.thread_time  # CPU time of this thread: the machine's other load does not count

    def timed(fn, log=None):
        def wrapper(*args, **kwargs):
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = clock() - t0
                spent[0] += dt
                if log is not None:
                    log.append(dt)
        return wrapper

    fly = loop._fly

    def timed_fly(ex):
        spent[0] = 0.0
        fly(ex)
        frame_physics.append(spent[0])
        mujoco.mj_copyData(scratch, world.model, world.data)
        t0 = clock()
        for _ in range(n_sub):
            mujoco.mj_step(world.model, scratch)
        bare.append((clock() - t0) / n_sub)

    # what the run's physics_seconds spans: the movers' update, World.step and the jitter meter's samples
    world.update_kinematics = timed(world.update_kinematics)
    world.step = timed(world.step, step_times)
    if loop.jitter is not None and hasattr(loop.jitter, "add_block"):
        loop.jitter.add_block = timed(loop.jitter.add_block)
    loop._fly = timed_fly
    rec = loop.run()
    hasher.feed_final_state(loop, rec)
    return {"scene": scene, "frames": rec.n, "error": rec.error, "n_sub": n_sub,
            "steps_per_frame": n_sub * (cfg.rates.control_hz // cfg.rates.camera_hz),
            "frame_physics_s": statistics.median(frame_physics),
            "world_step_s": statistics.median(step_times) / n_sub,
            "bare_step_s": statistics.median(bare), "digest": hasher.hexdigest()}


def _run(checkout: Path, scene: str, seconds: float) -> dict:
    """:func:`_measure` in a fresh process that imports ``sim`` from ``checkout``."""
    return run_in_checkout(__file__, checkout, scene, seconds)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_checkout_arguments(parser, scenes="vibration,chase_car", seconds=4.0)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(_measure(args.worker, args.seconds)))
        return 0
    checkouts = checkouts_of(args.ref, "sim/world/model.py", "physics_cost")
    if checkouts is None:
        return 2
    scenes = args.scenes.split(",")
    results: dict[tuple[str, str], list[dict]] = {(c, s): [] for c in checkouts for s in scenes}
    for rep, scene, name in alternating(checkouts, scenes, args.repeats):
        r = _run(checkouts[name], scene, args.seconds)
        results[name, scene].append(r)
        print(f"  {name:4s} {scene:10s} rep {rep}: physics {1e3 * r['frame_physics_s']:.2f} ms/frame, "
              f"World.step {1e6 * r['world_step_s']:.1f} us/step, mj_step {1e6 * r['bare_step_s']:.1f} us",
              flush=True)
    med = lambda rs, k: statistics.median(r[k] for r in rs)  # noqa: E731
    print(f"\nmedians over {args.repeats} runs of {args.seconds:g} s (per-run medians over frames):")
    print(f"{'scene':10s} {'code':4s} {'physics ms/frame':>16s} {'physics us/step':>15s} {'World.step us':>13s} "
          f"{'mj_step us':>10s} {'steps/frame':>11s}")
    for scene in scenes:
        for name in checkouts:
            rs = results[name, scene]
            spf = rs[0]["steps_per_frame"]
            print(f"{scene:10s} {name:4s} {1e3 * med(rs, 'frame_physics_s'):16.2f} "
                  f"{1e6 * med(rs, 'frame_physics_s') / spf:15.1f} {1e6 * med(rs, 'world_step_s'):13.1f} "
                  f"{1e6 * med(rs, 'bare_step_s'):10.1f} {spf:11d}")
        if "ref" in checkouts:
            ratio = med(results["ref", scene], "frame_physics_s") / med(results["this", scene], "frame_physics_s")
            print(f"{scene:10s} ref/this physics per frame: {ratio:.2f}x")
    if "ref" in checkouts:
        same = all(len({r["digest"] for c in checkouts for r in results[c, s]}) == 1 for s in scenes)
        print("results bit-identical between the checkouts (frames, images, final state, jitter): "
              + ("yes" if same else "NO"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
