"""The onboard computer's timeline: which frames the tracker takes, and when each result reaches the flight stack.

One model, in sim time, shared by ``uavtrack run`` (:class:`sim.loop.runner.ClosedLoop`)
and the env (:class:`sim.envs.ActiveTrackingEnv`); the scene's ``[onboard]``
section (:class:`scenes.config.OnboardConfig`) chooses it:

- ``fixed``: every frame is tracked; frame ``k``'s result lands
  ``latency_frames`` after its exposure.
- ``compute``: when the tracker is free at a frame's exposure it takes that
  frame (the newest); it is then busy for ``c = cost_ms * speed_factor``, and
  frames exposed meanwhile are never tracked. Frame ``k``'s result lands at
  ``t_k + c + transport_ms``, rounded up to the next control step (the flight
  stack flies on its own clock in between, as it does between frames). The
  cost is a recorded number, so a run replays bit for bit from it.
- ``measured``: the same rule with ``c`` = the frame's measured tracker wall
  time times ``speed_factor``: not reproducible.
"""

from __future__ import annotations

import math
from collections import deque

from scenes.config import SceneConfig

_EPS_S = 1e-9  # frame times are k / camera_hz in float: a frame exposed exactly when the tracker frees up is taken


class OnboardTimeline:
    """The tracker's busy periods and result arrivals over one run.

    Parameters
    ----------
    cfg : SceneConfig
    cost_ms : float, optional
        The tracker's per-frame cost on this machine, ms, for ``compute``
        timing (default ``cfg.onboard.cost_ms``; a calibrated run passes the
        calibrated value).
    calibrated : bool
        ``cost_ms`` was measured before this flight (:mod:`sim.loop.calibration`).

    Notes
    -----
    Call :meth:`takes` at each frame's exposure, :meth:`arrival_step` once per
    frame taken (in frame order), and :meth:`result_age` once per frame, in
    frame order, after the frame's own :meth:`arrival_step` if it was taken.
    """

    def __init__(self, cfg: SceneConfig, cost_ms: float | None = None, calibrated: bool = False) -> None:
        o = cfg.onboard
        r = cfg.rates
        self.timing = o.timing
        self.cost_ms = float(o.cost_ms if cost_ms is None else cost_ms)
        self.calibrated = calibrated
        self.speed_factor = float(o.speed_factor)
        self.transport_ms = float(o.transport_ms)
        self.control_hz = r.control_hz
        self.ctrl_per_frame = r.control_hz // r.camera_hz
        self.latency_steps = cfg.latency_control_steps
        self._busy_until = -math.inf  # sim time the tracker is free again, s
        self._arrivals: deque[tuple[int, float]] = deque()  # (available control step, frame time s), in order
        self._held_t = math.nan  # exposure time of the newest result the flight stack holds, s

    @property
    def active(self) -> bool:
        """Whether the tracker's computing time decides anything (``compute`` or ``measured`` timing)."""
        return self.timing != "fixed"

    @property
    def reproducible(self) -> bool:
        """Whether the timeline is a function of the recorded numbers alone (not of the wall clock)."""
        return self.timing != "measured"

    def takes(self, t: float) -> bool:
        """Whether the tracker is free for the frame exposed at ``t`` (s)."""
        return not self.active or t >= self._busy_until - _EPS_S

    def compute_s(self, track_s: float) -> float:
        """How long the onboard computer is busy with one frame, s (``track_s``: its measured wall time, s)."""
        per_frame_s = track_s if self.timing == "measured" else self.cost_ms / 1000.0
        return self.speed_factor * per_frame_s

    def arrival_step(self, k: int, t: float, track_s: float) -> int:
        """The control step at which frame ``k``'s result (exposed at ``t``, s) reaches the flight stack.

        Marks the tracker busy until ``t`` plus its compute time. Steps count
        from t = 0; ``k * ctrl_per_frame`` is the frame's own exposure step.
        """
        if not self.active:
            step = k * self.ctrl_per_frame + self.latency_steps
        else:
            busy = self.compute_s(track_s)
            self._busy_until = t + busy
            delay_s = busy + self.transport_ms / 1000.0
            step = k * self.ctrl_per_frame + math.ceil(delay_s * self.control_hz - 1e-9)
        self._arrivals.append((step, t))
        return step

    def result_age(self, k: int, t: float) -> float:
        """Age at frame ``k``'s exposure (``t``, s) of the newest result the flight stack holds, s; NaN before any.

        A result that lands on the exposure's own control step counts as held.
        """
        now = k * self.ctrl_per_frame
        q = self._arrivals
        while q and q[0][0] <= now:
            self._held_t = q.popleft()[1]
        return t - self._held_t

    def describe(self) -> dict:
        """The model's part of ``summary.json``'s ``onboard`` section (the record adds the frame counts)."""
        return {"timing": self.timing, "cost_ms": self.cost_ms if self.timing == "compute" else None,
                "calibrated": self.calibrated, "speed_factor": self.speed_factor, "transport_ms": self.transport_ms,
                "reproducible": self.reproducible}
