"""Pure-vision tracking: CPCF, its SRDCF-style baseline, OpenCV peers, the tracker protocol and the UAV123 benchmark."""

from .errors import AssetError, AssetWarning, DatasetError, TrackerError, TrackerInputError, TrackerUnavailableError
from .params import CPCFParams, srdcf_params
from .protocol import Tracker
from .registry import TRACKER_NAMES, available_trackers, create_tracker
from .result import TrackResult
from .specs import TrackerSource, TrackerSpecError
from .specs import build as build_tracker
from .specs import resolve as resolve_tracker

__all__ = [
    "AssetError", "AssetWarning", "CPCFParams", "DatasetError", "TRACKER_NAMES", "TrackResult", "Tracker",
    "TrackerError", "TrackerInputError", "TrackerSource", "TrackerSpecError", "TrackerUnavailableError",
    "available_trackers", "build_tracker", "create_tracker", "resolve_tracker", "srdcf_params",
]
