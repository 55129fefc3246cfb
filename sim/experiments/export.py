"""Export a simulated run as a UAV123-layout sequence (frames, annotations, visible fractions, sequences.json).

Hidden targets follow UAV123's convention: a frame whose target is out of
view, or less visible than the closed-loop scores require
(:data:`sim.loop.record.VISIBLE_MIN`), is annotated ``NaN,NaN,NaN,NaN``, so
``bench`` skips it as the closed-loop scores do. The visible fraction of every
frame is kept beside the annotation (``anno/visible/<name>.txt``), for users
who want their own threshold.

A run that stops early (a divergence, a signal, a full disk) still leaves a
consistent sequence: as many frames as annotation lines, the manifest's
``last_frame`` on the last of them, and ``"complete": false`` added there.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from scenes.config import SceneConfig

from ..loop.observers import Observer
from ..loop.record import VISIBLE_MIN
from ..loop.runner import ClosedLoop, RunOptions

JPEG_QUALITY = 95
VISIBLE_FOLDER = "visible"  # under anno/: one visible fraction per frame (a subfolder, so no reader takes it for boxes)
_FRAME_FILE = re.compile(r"^(\d{6})\.jpg$")


class ExportError(ValueError):
    """An export refused before flying (an unreadable ``sequences.json`` in the folder)."""


def _read_manifest(path: Path) -> dict:
    """The dataset's ``sequences.json`` (empty when there is none yet)."""
    if not path.exists():
        return {}
    try:
        manifest = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ExportError(f"{path}: cannot read the existing manifest ({exc})") from None
    if not isinstance(manifest, dict):
        raise ExportError(f"{path}: the existing manifest is not a JSON object")
    return manifest


def _write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path``; an OSError names the path even where the OS left it out (a full disk on close)."""
    try:
        with open(path, "wb") as fh:
            fh.write(data)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None


def _replace_atomically(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file, so a reader sees the old file or the new one."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        _write_bytes(tmp, text.encode())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def annotation_line(box: np.ndarray, visible: float) -> str:
    """One UAV123 annotation line for a frame.

    Parameters
    ----------
    box : ndarray, shape (4,)
        Projected target box, 1-based x, y, w, h px (NaN when out of view).
    visible : float
        Visible fraction of the target, 0-1 (NaN when not measured: the box stands).

    Returns
    -------
    str
        ``x,y,w,h`` rounded to integers, or ``NaN,NaN,NaN,NaN`` when the box
        is not finite or the target is less than ``VISIBLE_MIN`` visible.
    """
    b = np.asarray(box, float)
    if not np.all(np.isfinite(b)) or (math.isfinite(visible) and visible < VISIBLE_MIN):
        return "NaN,NaN,NaN,NaN"
    return ",".join(str(int(round(v))) for v in b)


def visible_line(visible: float) -> str:
    """The side file's line for a frame: the visible fraction to 4 decimals, ``NaN`` when not measured."""
    return f"{visible:.4f}" if math.isfinite(visible) else "NaN"


class SequenceWriter(Observer):
    """Observer that writes every rendered frame as a JPEG and keeps its box and visible fraction.

    A frame counts (``len(self)``) only once its JPEG is wholly written, so the
    annotations never name a frame that is missing or cut short.
    """

    def __init__(self, frames_dir: Path) -> None:
        self.frames_dir = frames_dir
        frames_dir.mkdir(parents=True, exist_ok=True)
        self.boxes: list[np.ndarray] = []  # (4,) each, 1-based x, y, w, h px
        self.visible: list[float] = []  # visible fraction, 0-1 (NaN when not measured)
        self._params = [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]

    def __len__(self) -> int:
        return len(self.boxes)

    def on_frame(self, row, bgr: np.ndarray, result) -> None:
        k = len(self.boxes) + 1  # UAV123 frame files are 1-based and contiguous
        ok, jpeg = cv2.imencode(".jpg", bgr, self._params)
        if not ok:
            raise OSError(f"cannot encode frame {k} as JPEG")
        _write_bytes(self.frames_dir / f"{k:06d}.jpg", jpeg.tobytes())
        self.boxes.append(np.asarray(row.truth_box, float).copy())
        self.visible.append(float(row.visible))

    def remove_uncounted_frames(self) -> list[Path]:
        """Delete frame files beyond the counted ones (one cut short, or left by a longer earlier export)."""
        removed = []
        for path in self.frames_dir.iterdir():
            m = _FRAME_FILE.match(path.name)
            if m and int(m.group(1)) > len(self.boxes):
                path.unlink()
                removed.append(path)
        return removed


@dataclass(frozen=True, kw_only=True)
class ExportResult:
    """What :func:`export_sequence` wrote.

    Attributes
    ----------
    root : Path
        The dataset folder.
    name : str
        Sequence name (the scene's).
    frames : int
        Frames written; the annotation and visible files have as many lines.
    planned : int
        Frames the export was asked for.
    hidden : int
        Frames with the target in view but under ``VISIBLE_MIN`` visible, annotated NaN.
    error : str or None
        Why the run stopped early (``"interrupted"``, ``"SimulationDiverged: ..."``); None when it ran to the end.
    """

    root: Path
    name: str
    frames: int
    planned: int
    hidden: int
    error: str | None

    @property
    def complete(self) -> bool:
        return self.error is None and self.frames == self.planned


def write_annotations(root: Path, name: str, boxes: list[np.ndarray], visible: list[float]) -> int:
    """Write ``anno/<name>.txt`` and ``anno/visible/<name>.txt``; returns how many frames were hidden (NaN'd)."""
    anno = root / "anno"
    (anno / VISIBLE_FOLDER).mkdir(parents=True, exist_ok=True)
    lines = [annotation_line(b, v) for b, v in zip(boxes, visible)]
    _replace_atomically(anno / f"{name}.txt", "\n".join(lines) + "\n")
    _replace_atomically(anno / VISIBLE_FOLDER / f"{name}.txt", "\n".join(visible_line(v) for v in visible) + "\n")
    return sum(1 for b, line in zip(boxes, lines) if np.all(np.isfinite(b)) and line.startswith("NaN"))


def export_sequence(cfg: SceneConfig, root: Path, frames: int | None = None, tracker: str = "oracle",
                    stop=None) -> ExportResult:
    """Fly ``cfg`` and write it under ``root`` in UAV123 layout.

    Boxes are 1-based x,y,w,h rounded to integers like UAV123's; frames
    where the target is out of view or under ``VISIBLE_MIN`` visible get
    ``NaN,NaN,NaN,NaN``. An existing ``sequences.json`` is extended, so
    several scenes can share a folder.

    Parameters
    ----------
    cfg : SceneConfig
    root : Path
        Dataset folder (``data_seq/``, ``anno/``, ``sequences.json``).
    frames : int, optional
        Frames to write (default: the scene's duration).
    tracker : str
        What steers the camera while recording.
    stop : object, optional
        Given the loop through ``stop.attach(loop)`` once it is built (the
        CLI's signal handler, which ends the run at a frame boundary).

    Returns
    -------
    ExportResult
        Check ``complete``: a run that diverged or was stopped still writes
        its frames consistently, and says so here.

    Raises
    ------
    ExportError
        When ``root`` holds a ``sequences.json`` that cannot be read (before flying).
    OSError
        When a file cannot be written (it names the path); the frames written
        before it are annotated first where the disk allows.
    """
    name = cfg.name
    _read_manifest(root / "sequences.json")  # refuse an unreadable one before flying, not after
    duration = None if frames is None else frames / cfg.rates.camera_hz
    planned = int(round((duration if duration is not None else cfg.duration_s) * cfg.rates.camera_hz))
    writer = SequenceWriter(root / "data_seq" / name)
    loop = ClosedLoop(cfg, RunOptions(tracker=tracker, duration_s=duration), observer=writer)
    if stop is not None:
        stop.attach(loop)
    try:
        error = loop.run().error
    except BaseException:
        _finish(root, name, writer, complete=False, best_effort=True)
        raise
    hidden = _finish(root, name, writer, complete=error is None and len(writer) == planned)
    return ExportResult(root=root, name=name, frames=len(writer), planned=planned, hidden=hidden, error=error)


def _finish(root: Path, name: str, writer: SequenceWriter, complete: bool, best_effort: bool = False) -> int:
    """Make frames, annotations and manifest agree on ``len(writer)`` frames; returns the hidden count.

    With ``best_effort`` (an error is already on its way up) a second failure
    is swallowed, so the first one is what the user reads.
    """
    try:
        writer.remove_uncounted_frames()
        if len(writer) == 0:
            return 0  # nothing to annotate: a sequence needs a first box, so the manifest is left alone
        hidden = write_annotations(root, name, writer.boxes, writer.visible)
        manifest_path = root / "sequences.json"
        manifest = _read_manifest(manifest_path)
        manifest[name] = {"folder": name, "first_frame": 1, "last_frame": len(writer)}
        if not complete:  # a complete entry keeps the plain UAV123-layout manifest's three keys
            manifest[name]["complete"] = False
        _replace_atomically(manifest_path, json.dumps(manifest, indent=1))
        return hidden
    except (OSError, ExportError):
        if best_effort:
            return 0
        raise
