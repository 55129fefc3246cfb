"""Track-loss policy: a confidence that stays low for long enough means the track is lost."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class TrackLossParams:
    psrm_threshold: float = 8.0  # confidence below this counts as weak (CPCF PSRM units)
    lost_after_s: float = 0.5  # weak this long -> lost, s
    recover_after_s: float = 0.3  # strong this long while lost -> recovered, s


@dataclass(frozen=True)
class TrackEvent:
    time: float  # s
    kind: str  # "lost" or "recovered"
    score: float


class TrackLossMonitor:
    """Feeds on per-frame confidence; reports lost/recovered transitions."""

    def __init__(self, params: TrackLossParams = TrackLossParams()) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        self.lost = False
        self._weak_since: float | None = None
        self._strong_since: float | None = None
        self.events: list[TrackEvent] = []

    def update(self, t: float, score: float) -> TrackEvent | None:
        """Record one frame's confidence (NaN counts as weak); returns an event on a transition."""
        p = self.params
        weak = not (math.isfinite(score) and score >= p.psrm_threshold)
        event = None
        if weak:
            self._strong_since = None
            if self._weak_since is None:
                self._weak_since = t
            if not self.lost and t - self._weak_since >= p.lost_after_s:
                self.lost = True
                event = TrackEvent(t, "lost", score)
        else:
            self._weak_since = None
            if self._strong_since is None:
                self._strong_since = t
            if self.lost and t - self._strong_since >= p.recover_after_s:
                self.lost = False
                event = TrackEvent(t, "recovered", score)
        if event is not None:
            self.events.append(event)
        return event
