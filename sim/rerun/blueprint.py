"""The default viewer layouts, built in code: one for a closed-loop run, one for the offline benchmark.

rerun is imported inside the functions: :func:`sim.rerun.sinks.open_stream`
calls them once the recording has started (and rerun's allocator is set).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sim.rerun import paths

if TYPE_CHECKING:
    import rerun.blueprint as rrb

EYE_OFFSET_M = (-12.0, -16.0, 9.0)  # the 3-D view's starting eye relative to the vehicle, m (world)


def _history() -> "rrb.VisibleTimeRanges":
    """Everything from the start of the run up to the time cursor, on both timelines."""
    import rerun.blueprint as rrb

    return rrb.VisibleTimeRanges([
        rrb.VisibleTimeRange("frame", start=rrb.TimeRangeBoundary.infinite(),
                             end=rrb.TimeRangeBoundary.cursor_relative(seq=0)),
        rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.infinite(),
                             end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0))])


def loop_blueprint(tracker_maps: bool = True, uav_start: np.ndarray | None = None,
                   result_age: bool = False) -> "rrb.Blueprint":
    """Camera view (image and both boxes) with the tracker maps on the left; 3-D scene, plots and events on the right.

    The 2-D view's origin is the camera entity, so it shows the one logged
    image with its boxes; the 3-D view shows the same image in the frustum.
    The trails accumulate their segments through a per-entity visible time
    range (start of the run to the cursor). Given ``uav_start`` (m, world),
    the 3-D eye starts near the vehicle and follows it; otherwise it frames
    the whole town. ``result_age`` adds the age of the result the flight
    stack holds to the tracking plots (runs with onboard timing).
    """
    import rerun.blueprint as rrb

    camera = rrb.Spatial2DView(origin=paths.CAMERA, name="camera: tracker (orange) vs truth (green)")
    maps = rrb.Horizontal(*(rrb.Spatial2DView(origin=paths.loop_map(name), name=title)
                           for _, name, title in paths.TRACKER_MAPS))
    left = rrb.Vertical(camera, maps, row_shares=[3, 1]) if tracker_maps else camera

    def series(path: str, name: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin=path, name=name)

    plots = rrb.Tabs(
        rrb.Grid(series(paths.CENTER_ERROR, "centre error (px)"), series(paths.IOU, "IoU"),
                 series(paths.PSRM, "PSRM"), series(paths.H_K, "h_k"),
                 *([series(paths.RESULT_AGE, "result age (s)")] if result_age else []), name="tracking"),
        rrb.Vertical(series(paths.GIMBAL_ERROR, "gimbal error (deg)"), series(paths.GIMBAL_RATE, "gimbal rate (deg/s)"),
                     name="gimbal"),
        rrb.Vertical(series(paths.STANDOFF, "standoff error (m)"), series(paths.SPEED, "target speed (m/s)"),
                     name="chase"),
        series(paths.RUNTIME_ROOT, "runtime (ms)"),
    )
    eye = None
    if uav_start is not None:
        start = np.asarray(uav_start, float)
        eye = rrb.EyeControls3D(position=start + EYE_OFFSET_M, look_target=start, tracking_entity=paths.UAV)
    world = rrb.Spatial3DView(origin=paths.WORLD, name="world", eye_controls=eye,
                              overrides={f"/{p}": _history() for p in paths.TRAILS})
    right = rrb.Vertical(world, plots, rrb.TextLogView(origin=paths.EVENTS, name="events"), row_shares=[3, 2, 1])
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[3, 2]), collapse_panels=True)


def bench_blueprint(tracker_names: list[str]) -> "rrb.Blueprint":
    """The frame with the truth and every tracker's box, each tracker's maps below; plots and sequences on the right."""
    import rerun.blueprint as rrb

    maps = [rrb.Spatial2DView(origin=paths.bench_maps(n), name=f"{n} maps") for n in tracker_names]
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Vertical(rrb.Spatial2DView(origin=paths.BENCH_CAMERA, name="frame: truth (green) and trackers"),
                     rrb.Horizontal(*maps) if maps else rrb.TextLogView(origin=paths.EVENTS), row_shares=[3, 1]),
        rrb.Vertical(rrb.TimeSeriesView(origin=paths.BENCH_PLOTS, name="PSRM and centre error"),
                     rrb.TextLogView(origin=paths.EVENTS, name="sequences")), column_shares=[3, 2]), collapse_panels=True)
