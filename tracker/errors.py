"""Typed errors raised by the tracker package."""


class TrackerError(Exception):
    """Base class of every error the tracker package raises on purpose."""


class TrackerInputError(TrackerError, ValueError):
    """A frame or box handed to a tracker is unusable."""


class TrackerUnavailableError(TrackerError):
    """A tracker was asked for by name but cannot be built here."""


class AssetError(TrackerError):
    """A data asset (such as the Color Names table) is missing or corrupt."""


class DatasetError(TrackerError):
    """A benchmark data folder is malformed; the message names file and line."""


class AssetWarning(RuntimeWarning):
    """A data asset is unavailable and the tracker runs without what it provides."""


class TrackerFailed(TrackerError, RuntimeError):
    """A tracker's own code failed: it raised, returned something malformed, died or gave no answer in time.

    Whatever its cause, it counts against the tracker (a run ends with the
    outcome ``tracker_failed``), never against the testbed.

    Parameters
    ----------
    message : str
        One line: the tracker, the frame and the reason.
    tracker : str, optional
        The tracker's spec or name.
    frame : int, optional
        The frame it failed on (None: while it was being built).
    reason : str, optional
        Why, in a few words (default: ``message``).
    """

    def __init__(self, message: str, *, tracker: str | None = None, frame: int | None = None,
                 reason: str | None = None) -> None:
        super().__init__(message)
        self.tracker, self.frame, self.reason = tracker, frame, reason or message

    def __reduce__(self):  # keep the keyword attributes across a pipe
        return (_rebuild_failed, (self.args[0], self.tracker, self.frame, self.reason))


def _rebuild_failed(message, tracker, frame, reason) -> TrackerFailed:
    return TrackerFailed(message, tracker=tracker, frame=frame, reason=reason)


class MalformedResult(TrackerError, TypeError):
    """A tracker returned something that is not a :class:`tracker.result.TrackResult` with 4 numbers and a score."""
