"""Entity paths and colours of the rerun logs, defined once for the loggers and the blueprints.

The closed-loop tree follows the kinematic chain (right-handed, Z up)::

    world                                   ViewCoordinates; the static scene under world/static
    world/uav                               Transform3D per frame; /body a static box
    world/uav/gimbal/camera                 Pinhole (static) + Transform3D per frame
    world/uav/gimbal/camera/image           the camera frame, once: AV1 or H.264 VideoStream, or JPEG
    world/uav/gimbal/camera/image/{track,truth}   Boxes2D in image pixels
    world/target                            Transform3D per frame; /box static
    world/trails/{uav,target}               LineStrips3D, one new segment at a time
    tracker/{response,shifted,consistency}  colour-mapped tracker maps
    plots/{tracking,gimbal,chase,runtime}/...  Scalars
    events                                  TextLog

The offline benchmark's tree is flat: ``camera/image`` with one box entity
per tracker and the truth, ``tracker/<name>/<map>``, ``plots/<metric>/<name>``.
"""

from __future__ import annotations

import cv2
import numpy as np

Rgb = tuple[int, int, int]

# ---------------------------------------------------------------- closed loop
WORLD = "world"
STATIC = "world/static"
UAV = "world/uav"
UAV_BODY = "world/uav/body"
CAMERA = "world/uav/gimbal/camera"
IMAGE = f"{CAMERA}/image"
TRUTH_BOX = f"{IMAGE}/truth"
TRACK_BOX = f"{IMAGE}/track"
TARGET = "world/target"
TARGET_BOX = "world/target/box"
UAV_TRAIL = "world/trails/uav"
TARGET_TRAIL = "world/trails/target"
TRAILS = (UAV_TRAIL, TARGET_TRAIL)
# the tracker's maps: (TrackResult attribute, entity name, view title)
TRACKER_MAPS = (("response", "response", "response R_k"),
                ("shifted_response", "shifted", "shifted map M"),
                ("consistency_map", "consistency", "consistency map"))


def loop_map(name: str) -> str:
    """A tracker map of the closed loop (``name`` from :data:`TRACKER_MAPS`)."""
    return f"tracker/{name}"


CENTER_ERROR = "plots/tracking/center_error_px"
IOU = "plots/tracking/iou"
PSRM = "plots/tracking/psrm"
H_K = "plots/tracking/h_k"
RESULT_AGE = "plots/tracking/result_age_s"  # onboard timing compute/measured: age of the result the stack holds
GIMBAL_ERROR = "plots/gimbal/error_deg"
GIMBAL_RATE = "plots/gimbal/rate_dps"
STANDOFF = "plots/chase/standoff_error_m"
SPEED = "plots/chase/target_speed_mps"
RUNTIME_ROOT = "plots/runtime"
RUNTIME = "plots/runtime/frame_ms"
EVENTS = "events"

# ---------------------------------------------------------------- benchmark
BENCH_CAMERA = "camera"
BENCH_IMAGE = "camera/image"
BENCH_TRUTH = "camera/image/truth"
BENCH_PLOTS = "plots"


def bench_box(tracker: str) -> str:
    """A tracker's box in the benchmark log."""
    return f"{BENCH_IMAGE}/{tracker}"


def bench_maps(tracker: str) -> str:
    """The root of a tracker's maps in the benchmark log (its view's origin)."""
    return f"tracker/{tracker}"


def bench_map(tracker: str, name: str) -> str:
    """One of a tracker's maps in the benchmark log (``name`` from :data:`TRACKER_MAPS`)."""
    return f"{bench_maps(tracker)}/{name}"


def bench_plot(metric: str, tracker: str) -> str:
    """One tracker's series of ``metric`` (``psrm``, ``center_error_px``) in the benchmark log."""
    return f"{BENCH_PLOTS}/{metric}/{tracker}"


# ---------------------------------------------------------------- colours (RGB)
TRACK_COLOR: Rgb = (255, 170, 0)  # the tracker's box and the series computed from it
TRUTH_COLOR: Rgb = (40, 220, 90)  # the projected ground truth
UAV_COLOR: Rgb = (230, 120, 30)  # the vehicle's body, trail and standoff
TARGET_TRAIL_COLOR: Rgb = (220, 40, 40)
PSRM_COLOR: Rgb = (120, 160, 255)
H_K_COLOR: Rgb = (200, 120, 255)
PAN_COLOR: Rgb = (255, 120, 80)
TILT_COLOR: Rgb = (80, 160, 255)
RENDER_COLOR: Rgb = (120, 160, 255)
CONTROL_COLOR: Rgb = (200, 200, 200)
# the benchmark's trackers, in the order given
BENCH_PALETTE: tuple[Rgb, ...] = ((255, 170, 0), (80, 160, 255), (230, 80, 200), (255, 255, 80), (120, 255, 255))

# static series styles of the closed-loop plots: path -> (series names, colours)
SERIES: dict[str, tuple[list[str], list[Rgb]]] = {
    CENTER_ERROR: (["centre error (px)"], [TRACK_COLOR]),
    IOU: (["IoU"], [TRACK_COLOR]),
    PSRM: (["PSRM"], [PSRM_COLOR]),
    H_K: (["h_k"], [H_K_COLOR]),
    RESULT_AGE: (["result age (s)"], [TRACK_COLOR]),
    GIMBAL_ERROR: (["pan error", "tilt error"], [PAN_COLOR, TILT_COLOR]),
    GIMBAL_RATE: (["pan rate", "tilt rate"], [PAN_COLOR, TILT_COLOR]),
    STANDOFF: (["standoff error (m)"], [UAV_COLOR]),
    SPEED: (["true speed", "estimated speed"], [TRUTH_COLOR, TRACK_COLOR]),
    RUNTIME: (["render", "track", "control"], [RENDER_COLOR, TRACK_COLOR, CONTROL_COLOR]),
}

_TURBO_RGB = cv2.cvtColor(cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_TURBO),
                          cv2.COLOR_BGR2RGB)[:, 0, :]


def colormap(values: np.ndarray) -> np.ndarray:
    """Min-max normalised map, shape (H, W) -> (H, W, 3) uint8 RGB in the turbo colour map."""
    v = np.asarray(values, np.float32)
    lo, hi = float(np.min(v)), float(np.max(v))
    scaled = np.zeros(v.shape, np.uint8) if hi <= lo else ((v - lo) * (255.0 / (hi - lo))).astype(np.uint8)
    return _TURBO_RGB[scaled]
