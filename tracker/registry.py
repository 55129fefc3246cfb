"""The built-in trackers, by name.

This is the one list of built-in names. Everything that takes a tracker
(CLI, sweep files, the tracker process, workers, benchmarks) names it through
:mod:`tracker.specs`, which also accepts installed plugins and
``package.module:attr``; only :mod:`tracker.specs` reads this module's tables.
"""

from __future__ import annotations

from .appearance import AppearanceConfidence
from .bacf import BACFTracker
from .cpcf import CPCFTracker
from .errors import TrackerUnavailableError
from .fdsst import FDSSTTracker
from .kcf import KCFTracker
from .nanotrack import FETCH_COMMAND, NanoTracker, find_weights, nanotrack_available
from .opencv_peers import OPENCV_TRACKERS, OpenCVTracker, opencv_available
from .params import CPCFParams, srdcf_params
from .staple import StapleTracker
from .strcf import STRCFTracker

# The variant behind plain "cpcf": the one that measured better on UAV123 (see README).
DEFAULT_CPCF_VARIANT = "reference"

CPCF_FAMILY = {
    "cpcf": lambda: CPCFParams(variant=DEFAULT_CPCF_VARIANT),
    "cpcf_reference": lambda: CPCFParams(variant="reference"),
    "cpcf_paper": lambda: CPCFParams(variant="paper"),
    "srdcf": lambda: srdcf_params(CPCFParams(variant=DEFAULT_CPCF_VARIANT)),
}

# The seed paper's correlation-filter peers, built in: name -> tracker class (``params_class`` names its parameters).
CF_PEERS = {
    "kcf": KCFTracker,
    "fdsst": FDSSTTracker,
    "staple": StapleTracker,
    "bacf": BACFTracker,
    "strcf": STRCFTracker,
}

NANOTRACK = "nanotrack"

# found/lost trackers whose box can leave the target while they say found: wrapped in an appearance check
APPEARANCE_CHECKED = ("mil",)

TRACKER_NAMES = tuple(CPCF_FAMILY) + tuple(CF_PEERS) + (NANOTRACK,) + tuple(OPENCV_TRACKERS)
# adapters for a third-party build that replaces this project's OpenCV (both install cv2): listed as optional
OPTIONAL = tuple(n for n, (_, package) in OPENCV_TRACKERS.items() if package != "opencv-python-headless")

DESCRIPTIONS = {
    "cpcf": f"CPCF ({DEFAULT_CPCF_VARIANT} variant): consistency-pursued correlation filter",
    "cpcf_reference": "CPCF, the reference implementation's label and update rules",
    "cpcf_paper": "CPCF as the paper writes it",
    "srdcf": "SRDCF-style baseline: CPCF without the consistency term",
    "kcf": "KCF (Henriques et al. 2015): kernelized correlation filter, HOG and a Gaussian kernel",
    "fdsst": "fDSST (Danelljan et al. 2017): PCA-compressed HOG filter, 17 scales interpolated to 33",
    "staple": "Staple (Bertinetto et al. 2016): HOG correlation filter merged with a colour-histogram score",
    "bacf": "BACF (ICCV 2017): background-aware correlation filter, fHOG, 5-scale search",
    "strcf": "STRCF (CVPR 2018): spatial-temporal regularised correlation filter, gray + fHOG + CN",
    "nanotrack": "NanoTrack v2 Siamese tracker (OpenCV DNN)",
    "csrt_opencv": "OpenCV CSRT (discriminative correlation filter with channel reliability; contrib build)",
    "kcf_opencv": "OpenCV KCF (kernelized correlation filter; contrib build)",
    "mil": "OpenCV MIL (multiple-instance learning; not repeatable), confidence from an appearance check",
}


def unavailable_reason(name: str) -> str | None:
    """Why built-in ``name`` cannot be built here (None if it can), without building it.

    NanoTrack needs ``cv2.TrackerNano`` and its weights; ``csrt_opencv`` and
    ``kcf_opencv`` need OpenCV's contrib build.
    """
    if name in CPCF_FAMILY or name in CF_PEERS:
        return None
    if name == NANOTRACK:
        if not nanotrack_available():
            return "the installed cv2 has no TrackerNano (needs OpenCV >= 4.7)"
        if find_weights() is None:
            return f"missing weights (building tries to download them; or run {FETCH_COMMAND})"
        return None
    if name in OPENCV_TRACKERS:
        if opencv_available(name):
            return None
        return f"missing contrib build: pip install {OPENCV_TRACKERS[name][1]}"
    return f"{name!r} is not a built-in tracker"


def available_trackers() -> list[str]:
    """Built-in names that :func:`create_tracker` can build with the installed packages.

    ``nanotrack`` also needs its weights, which are checked (and fetched) when
    it is built; :func:`unavailable_reason` checks them too.
    """
    return [n for n in TRACKER_NAMES
            if n in CPCF_FAMILY or n in CF_PEERS or (n == NANOTRACK and nanotrack_available()) or opencv_available(n)]


def default_params(name: str) -> CPCFParams:
    """The parameter set behind a CPCF-family name."""
    if name not in CPCF_FAMILY:
        raise TrackerUnavailableError(f"{name!r} is not a CPCF-family tracker ({', '.join(CPCF_FAMILY)})")
    return CPCF_FAMILY[name]()


def create_tracker(name: str, params: CPCFParams | None = None, cn_table="auto"):
    """Build a built-in tracker by name (:func:`tracker.specs.build` builds any spec).

    Parameters
    ----------
    name : str
        One of :data:`TRACKER_NAMES`.
    params : CPCFParams or a peer's params (e.g. KCFParams), optional
        Overrides the defaults of a CPCF-family tracker or of a
        :data:`CF_PEERS` tracker (its own parameter class).
    cn_table : ndarray, path, "auto" or None
        Color Names table for CPCF-family trackers and STRCF.

    Raises
    ------
    TrackerUnavailableError
        Unknown name, params for a tracker that takes none, or an OpenCV tracker the installed cv2 lacks (the
        message names the package to install).
    AssetError
        NanoTrack's weights are absent (and not downloadable) or corrupt.
    """
    if name in CPCF_FAMILY:
        return CPCFTracker(params or CPCF_FAMILY[name](), cn_table=cn_table, name=name)
    if name in CF_PEERS:
        cls = CF_PEERS[name]
        if params is not None and not isinstance(params, cls.params_class):
            raise TrackerUnavailableError(f"{name!r} takes {cls.params_class.__name__}, not {type(params).__name__}")
        return cls(params, cn_table=cn_table, name=name)
    if params is not None and (name == NANOTRACK or name in OPENCV_TRACKERS):
        raise TrackerUnavailableError(f"{name!r} takes no CPCFParams")
    if name == NANOTRACK:
        return NanoTracker()
    if name in APPEARANCE_CHECKED:
        # MIL says found on the background too: its confidence comes from the box's appearance (tracker.appearance)
        return AppearanceConfidence(OpenCVTracker(name))
    if name in OPENCV_TRACKERS:
        return OpenCVTracker(name)
    raise TrackerUnavailableError(f"unknown tracker {name!r}; built-in: {', '.join(TRACKER_NAMES)}")
