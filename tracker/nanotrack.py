"""NanoTrack v2 (OpenCV's ``cv2.TrackerNano``): its weights and its adapter.

The two ONNX files are third-party data (Apache-2.0, HonglinChu/SiamTrackers)
and are never committed. They are found, in order, in an explicit folder, in
``$UAVTRACK_NANOTRACK``, or in the user cache that
``uavtrack assets fetch nanotrack`` fills; when none holds them the cache is
filled from the source repository (when this machine is online). Every file
is checked against its pinned size and SHA-256 before OpenCV sees it.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2

from .color_names import cache_root, locate_asset
from .confidence import ramp
from .download import check_url, fetch_bytes
from .errors import AssetError, TrackerInputError, TrackerUnavailableError
from .opencv_peers import OpenCVTracker

NANOTRACK_ENV = "UAVTRACK_NANOTRACK"
FETCH_COMMAND = "uavtrack assets fetch nanotrack"
NANOTRACK_URL = "https://raw.githubusercontent.com/HonglinChu/SiamTrackers/master/NanoTrack/models/nanotrackv2"


@dataclass(frozen=True, kw_only=True)
class WeightFile:
    """One pinned ONNX file."""

    name: str  # file name, in the weights folder and under the source URL
    sha256: str  # hex digest of the file's bytes
    size: int  # bytes


BACKBONE = WeightFile(name="nanotrack_backbone_sim.onnx", size=1056849,
                      sha256="530bdd0cd00f19afab79a863e71ba71e3312395a5dc9151af675082bdaaa2fc4")
HEAD = WeightFile(name="nanotrack_head_sim.onnx", size=726198,
                  sha256="0d8c0637be849f092cc7236cae02e55c8b9455ebe37ba50601d6115db4247cd9")
WEIGHT_FILES = (BACKBONE, HEAD)

_MISSING_HINT = (f"set {NANOTRACK_ENV} to a folder holding {BACKBONE.name} and {HEAD.name}, "
                 f"or run '{FETCH_COMMAND}'")


def cache_dir() -> Path:
    """Where ``uavtrack assets fetch nanotrack`` stores the weights."""
    return cache_root() / "nanotrack"


def nanotrack_available() -> bool:
    """Whether the installed cv2 has ``TrackerNano`` (the weights are checked when one is built)."""
    return hasattr(cv2, "TrackerNano_create") and hasattr(cv2, "TrackerNano_Params")


def _holds_weights(folder: Path) -> bool:
    return all((folder / f.name).is_file() for f in WEIGHT_FILES)


def find_weights(folder: str | os.PathLike | None = None) -> Path | None:
    """The weights folder: ``folder``, else ``$UAVTRACK_NANOTRACK``, else the cache if it holds them."""
    return locate_asset(folder, NANOTRACK_ENV, cache_dir(), _holds_weights)


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


_VERIFIED: dict[tuple, bool] = {}  # (path, size, mtime) of files already hashed in this process


def verify_weights(folder: str | os.PathLike) -> tuple[Path, Path]:
    """Check both files of ``folder`` against their pinned sizes and digests.

    Returns
    -------
    (backbone, head) : Path
        The verified files.

    Raises
    ------
    AssetError
        One line naming the missing or corrupt file and how to get good ones.
    """
    root = Path(folder)
    paths = []
    for wf in WEIGHT_FILES:
        path = root / wf.name
        if not path.is_file():
            raise AssetError(f"NanoTrack weights not found: {path} is missing ({_MISSING_HINT})")
        stat = path.stat()
        key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
        if not _VERIFIED.get(key):
            digest = file_digest(path) if stat.st_size == wf.size else None
            if digest != wf.sha256:
                found = f"SHA-256 {digest}" if digest else f"{stat.st_size} bytes"
                raise AssetError(f"NanoTrack weights corrupt: {path} has {found}, expected "
                                 f"{wf.size} bytes with SHA-256 {wf.sha256} (re-run '{FETCH_COMMAND}')")
            _VERIFIED[key] = True
        paths.append(path)
    return paths[0], paths[1]


def fetch_weights(dest: str | os.PathLike | None = None, url: str | None = None, timeout_s: float = 60.0,
                  opener: Callable | None = None) -> Path:
    """Download both ONNX files, verify them and store them in ``dest``.

    Parameters
    ----------
    dest : path-like, optional
        Destination folder; defaults to :func:`cache_dir`.
    url : str, optional
        Base URL, :data:`NANOTRACK_URL` by default; each file is fetched from
        ``url/<name>`` (``file://`` works too).
    timeout_s : float
        Network timeout per file, seconds.
    opener : callable(url, timeout=...) -> response, optional
        ``urllib.request.urlopen`` unless a test injects another.

    Returns
    -------
    Path
        The folder holding the verified files. A file whose digest does not
        match is not stored; a file already there and valid is kept.
    """
    target = Path(dest) if dest is not None else cache_dir()
    url = NANOTRACK_URL if url is None else url
    check_url(url, "NanoTrack weights")
    for wf in WEIGHT_FILES:
        path = target / wf.name
        if path.is_file() and path.stat().st_size == wf.size and file_digest(path) == wf.sha256:
            continue
        source = f"{url.rstrip('/')}/{wf.name}"
        data = fetch_bytes(source, wf.size, "NanoTrack weights", timeout_s=timeout_s, opener=opener)
        digest = hashlib.sha256(data).hexdigest()
        if digest != wf.sha256:
            raise AssetError(f"NanoTrack weights from {source} have SHA-256 {digest}, expected {wf.sha256}; "
                             f"nothing stored")
        target.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.part")  # per process: sweep workers may fetch at once
        try:
            tmp.write_bytes(data)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)  # a failed write or rename leaves no partial file behind
    return target


def resolve_weights(folder: str | os.PathLike | None = None) -> tuple[Path, Path]:
    """Verified (backbone, head) paths; fills the cache from the source when nothing is configured.

    Raises
    ------
    AssetError
        One line naming ``$UAVTRACK_NANOTRACK`` and the fetch command when the
        weights are absent and cannot be downloaded, or are corrupt.
    """
    found = find_weights(folder)
    if found is None:
        try:
            found = fetch_weights()
        except AssetError as exc:
            raise AssetError(f"NanoTrack weights not found and not downloadable ({exc}); {_MISSING_HINT}") from None
    return verify_weights(found)


class NanoTracker(OpenCVTracker):
    """NanoTrack v2 through ``cv2.TrackerNano``, one OpenCV thread, DNN on the CPU.

    ``TrackResult.score`` is NanoTrack's raw tracking score
    (``getTrackingScore()``: the classification score of the chosen box, in
    [0, 1]), not CPCF's PSRM scale.

    Parameters
    ----------
    weights : path-like, optional
        Folder with the two ONNX files (see :func:`resolve_weights`).
    confidence_floor, confidence_full : float
        Scores at confidence 0 and 1 (:meth:`confidence`): NanoTrack scores
        0.985-0.995 on the target (5th-95th percentile) and a median 0.89 with
        the target gone, so only its top decile means anything.
    """

    confidence_is_evidence = True  # a real classification score, unlike the found flag of the other OpenCV trackers

    def __init__(self, weights: str | os.PathLike | None = None, confidence_floor: float = 0.90,
                 confidence_full: float = 0.99) -> None:
        if not 0 <= confidence_floor < confidence_full <= 1:
            raise TrackerInputError(f"NanoTracker: confidence_floor {confidence_floor!r} must be below "
                                    f"confidence_full {confidence_full!r}, both in [0, 1]")
        self.confidence_floor, self.confidence_full = float(confidence_floor), float(confidence_full)
        if not nanotrack_available():
            raise TrackerUnavailableError(
                f"tracker 'nanotrack' needs cv2.TrackerNano (opencv-python-headless >= 4.7); "
                f"the installed cv2 {cv2.__version__} does not provide it")
        backbone, head = resolve_weights(weights)
        params = cv2.TrackerNano_Params()
        params.backbone = str(backbone)
        params.neckhead = str(head)
        params.backend = cv2.dnn.DNN_BACKEND_OPENCV
        params.target = cv2.dnn.DNN_TARGET_CPU
        cv2.setNumThreads(1)  # process-wide: NanoTrack's speed and results are quoted for one thread

        def factory():
            # OpenCV 5 logs a warning per net that its new engine ignores the target; the target is the CPU anyway.
            level = cv2.utils.logging.getLogLevel()
            cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
            try:
                return cv2.TrackerNano_create(params)
            except cv2.error as exc:
                raise AssetError(f"OpenCV cannot load the NanoTrack weights {backbone.parent}: {exc.msg}") from None
            finally:
                cv2.utils.logging.setLogLevel(level)

        super().__init__("nanotrack", factory=factory)
        self.features = [f"nanotrack-v2-opencv-{cv2.__version__}"]

    def _score(self, found: bool) -> float:
        return float(self._tracker.getTrackingScore())

    def confidence(self, score: float) -> float:
        """The Siamese score on the 0-1 scale: linear from ``confidence_floor`` to ``confidence_full``."""
        return ramp(score, self.confidence_floor, self.confidence_full)
