"""Calibrating a tracker's per-frame cost on this machine, before a flight with ``onboard.timing = "compute"``.

The cost is the median update time over the scene's first frames, rendered
at its resolution with its image degradations: the movers move to each
frame's time while the vehicle and the gimbal stay at their start (the
tracker follows the target as it drives out of a still camera's view; what
is timed is the update, whatever it finds). The tracker starts on frame 0's
ground truth, tracks ``calibration_warmup`` frames untimed (caches, JIT
compilation), then ``calibration_frames`` timed ones.

It runs on a world, camera and tracker of its own, closed before the flight
is built or run, so the flight's own random streams and tracker state are
never touched: a run given the calibrated ``cost_ms`` replays bit for bit.
"""

from __future__ import annotations

import statistics

from scenes.config import SceneConfig
from tracker.errors import TrackerInputError
from tracker.specs import classify as classify_tracker

from ..sensors.camera import check_gl, intrinsics_of
from ..sensors.capture import Capture
from ..sensors.truth import GroundTruth
from ..world import World
from .frame_interval import vehicle_state
from .oracle import Oracle
from .seam import SeamError, open_seam, tracker_failure


def calibrate_cost_ms(cfg: SceneConfig, tracker: str, cn_table="auto") -> float:
    """The median tracker update time over the scene's first frames, ms.

    Parameters
    ----------
    cfg : SceneConfig
        The scene the flight will fly (its resolution, degradations, movers
        and ``onboard.calibration_*`` counts).
    tracker : str
        A tracker spec (:mod:`tracker.specs`) or ``"oracle"``; it runs in this
        process, in the seam an inline run uses (compute timing tracks
        synchronously).
    cn_table : ndarray, path, "auto" or None
        Color Names table for CPCF-family trackers.

    Raises
    ------
    TrackerInputError
        The tracker refused a frame (``frame`` names it); the flight would fail the same way.
    TrackerFailed
        The tracker's own failure on a calibration frame (an exception, a
        malformed result, a dead or silent process), named as a run names it
        (:func:`~sim.loop.seam.tracker_failure`).
    """
    o = cfg.onboard
    source = classify_tracker(tracker, allow_oracle=True)  # a user's module is imported in its own process only
    world = World(cfg)
    world.record_camera = False
    K = intrinsics_of(cfg)
    check_gl(world.model, K.width, K.height)
    parts: list = []
    try:
        capture = Capture(world, cfg, K)
        parts.append(capture)
        truth = GroundTruth(world.model, world.target_body, world.target_geoms, world.truth_camera_id, K,
                            visibility=cfg.truth.visibility)
        parts.append(truth)
        oracle = source.kind == "oracle"
        seam = Oracle() if oracle else open_seam(tracker, (K.height, K.width, 3), pipelined=False, cn_table=cn_table)
        parts.append(seam)
        if not oracle:
            seam.wait_ready()  # a tracker process that cannot build its tracker fails here
        times: list[float] = []
        for k in range(1 + o.calibration_warmup + o.calibration_frames):
            t = k / cfg.rates.camera_hz
            world.update_kinematics(t)
            world.sync_kinematics()
            frame = capture.capture(k)
            box = None
            if k == 0 or oracle:
                state = vehicle_state(world, t)
                box = truth.measure(world.data, state.cam_pos, state.cam_rot, world.target_state(t)).box
            init = box if k == 0 else None
            try:
                if oracle:
                    seam.submit(k, frame, init, truth_box=box)
                else:
                    seam.submit(k, frame, init)
                _, seconds = seam.collect()
            except TrackerInputError as exc:
                exc.frame = k
                raise
            except SeamError:  # the calibration's own misuse of its seam: a fault of the testbed
                raise
            except Exception as exc:  # noqa: BLE001 - whatever the tracker's code did is the tracker's failure
                raise tracker_failure(tracker, k, exc, init=k == 0, t=t) from exc
            if k > o.calibration_warmup:
                times.append(seconds)
        return 1e3 * statistics.median(times)
    finally:
        for part in reversed(parts):
            part.close()
