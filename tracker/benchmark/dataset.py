"""Reading UAV123-layout data folders.

Layout: ``data_seq/<folder>/NNNNNN.jpg``, ``anno/<name>.txt`` (x,y,w,h per
frame, 1-based) and an optional ``sequences.json`` mapping each name to its
folder and frame range. Without the manifest every annotation file is one
sequence starting at frame 1 in the folder of the same name.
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

from ..errors import DatasetError, TrackerInputError
from ..frames import check_box

_SPLIT = re.compile(r"[,\s]+")
# Sequence names become result file names and folders become paths under data_seq/: one plain path component each.
_SAFE_COMPONENT = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+=-]*")
_JPEG_SOI = b"\xff\xd8"
_JPEG_EOI = b"\xff\xd9"
_JPEG_TAIL_BYTES = 64  # encoders may pad after the end-of-image marker; look this far back for it
# Smallest frame side a tracker is given, px: a target and its context need room (8 fHOG cells of 4 px); UAV123's
# frames are 1280x720 (its 10 fps copy too), the simulator's cameras at least 160x120.
MIN_FRAME_PX = 32


def valid_box_mask(gt: np.ndarray) -> np.ndarray:
    """Frames (N,) whose ground truth (N, 4) can initialise or score a tracker: finite, positive size."""
    return np.all(np.isfinite(gt), axis=1) & (gt[:, 2] > 0) & (gt[:, 3] > 0)


def check_jpeg_complete(head: bytes, tail: bytes, where: str) -> None:
    """Refuse a JPEG whose end-of-image marker is missing: a truncated file.

    OpenCV decodes a truncated JPEG without an error (the missing rows come
    out gray; only libjpeg prints "Premature end of JPEG file", naming no
    file). Inside the entropy-coded data a 0xFF byte is always followed by
    0x00 or a restart marker, so FF D9 near the end means the image is
    complete. Files that do not start with the JPEG start-of-image marker
    are left to the decoder.

    Parameters
    ----------
    head, tail : bytes
        The file's first 2 bytes and its last ``_JPEG_TAIL_BYTES`` bytes.
    where : str
        Names the file in the error.

    Raises
    ------
    DatasetError
    """
    if head[:2] == _JPEG_SOI and _JPEG_EOI not in tail[-_JPEG_TAIL_BYTES:]:
        raise DatasetError(f"{where}: truncated JPEG (no end-of-image marker); re-extract or re-encode the file")


@dataclass(frozen=True)
class Sequence:
    """One evaluation sequence.

    Attributes
    ----------
    name : str
    frame_paths : tuple of Path
        One image per frame, in order.
    ground_truth : ndarray, shape (N, 4), float64
        x, y, w, h per frame, 1-based; NaN rows mark frames without a target.
    """

    name: str
    frame_paths: tuple[Path, ...]
    ground_truth: np.ndarray
    anno_path: Path | None = None  # the annotation file the ground truth came from
    first_frame: int = 1  # the number of frame_paths[0] in its folder (and of line 1 of the annotation)

    def __len__(self) -> int:
        return len(self.frame_paths)

    def where(self, index: int) -> str:
        """Names frame ``index`` (0-based) for an error message: file, sequence and frame number."""
        return f"{self.frame_paths[index]}: sequence {self.name!r}, frame {self.first_frame + index}"

    def load_frames(self) -> list[np.ndarray]:
        """Decode every frame (BGR uint8, or gray for single-channel files).

        Raises
        ------
        DatasetError
            Naming the file and frame of an unreadable, truncated or undecodable
            image, or of one whose size or channels differ from the first frame's.
        """
        frames = []
        for index in range(len(self.frame_paths)):
            img = read_frame(self.frame_paths[index], self.where(index))
            if frames and img.shape != frames[0].shape:
                raise DatasetError(f"{self.where(index)}: frame shape {img.shape} differs from the first frame's "
                                   f"{frames[0].shape} ({self.frame_paths[0].name})")
            frames.append(img)
        return frames

    def context_error(self, index: int, exc: TrackerInputError, tracker: str | None = None) -> DatasetError:
        """``exc``, raised by a tracker on frame ``index`` (0-based), as a DatasetError naming the frame."""
        return DatasetError(f"{self.where(index)}: {'' if tracker is None else f'tracker {tracker}: '}{exc}")


def read_frame(path: Path, where: str | None = None) -> np.ndarray:
    """Decode one frame (BGR uint8, or gray) and refuse unreadable, truncated or non-8-bit files.

    ``where`` names the frame in error messages (default: the path).
    """
    where = where or str(path)
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise DatasetError(f"{where}: cannot read image ({exc.strerror or exc})") from None
    check_jpeg_complete(data[:2].tobytes(), data[-_JPEG_TAIL_BYTES:].tobytes(), where)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise DatasetError(f"{where}: cannot decode image")
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    if img.dtype != np.uint8:
        raise DatasetError(f"{where}: image dtype {img.dtype} is not 8-bit")
    if min(img.shape[:2]) < MIN_FRAME_PX:
        raise DatasetError(f"{where}: image is {img.shape[1]}x{img.shape[0]} px; frames must be at least "
                           f"{MIN_FRAME_PX} px on each side to track in")
    return img


def read_boxes(path: Path) -> np.ndarray:
    """Parse an annotation or result file of x,y,w,h lines.

    Values may be separated by commas, tabs or spaces; ``NaN`` is allowed.

    Returns
    -------
    ndarray, shape (N, 4), float64

    Raises
    ------
    DatasetError
        Naming the file and line of the first malformed line.
    """
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read annotation file ({exc.strerror})") from None
    rows = []
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    for number, line in enumerate(lines, start=1):
        fields = [f for f in _SPLIT.split(line.strip()) if f]
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise DatasetError(f"{path}:{number}: malformed box line {line.strip()!r} (expected x,y,w,h)") from None
        if len(values) != 4 or any(math.isinf(v) for v in values):
            raise DatasetError(f"{path}:{number}: malformed box line {line.strip()!r} (expected x,y,w,h)")
        rows.append(values)
    if not rows:
        raise DatasetError(f"{path}: annotation file is empty")
    return np.asarray(rows, dtype=np.float64)


def _manifest(root: Path) -> dict[str, dict]:
    path = root / "sequences.json"
    if not path.exists():
        entries = {p.stem: {"folder": p.stem, "first_frame": 1, "last_frame": None}
                   for p in sorted((root / "anno").glob("*.txt"))}
        for name in entries:
            _check_component(name, f"{root / 'anno' / name}.txt: sequence name", "a result file name")
        return entries
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}:{exc.lineno}: invalid JSON ({exc.msg})") from None
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: not UTF-8 text (byte offset {exc.start})") from None
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: expected an object mapping sequence names to entries")
    for name, entry in data.items():
        _check_component(name, f"{path}: sequence name", "a result file name")
        if not isinstance(entry, dict) or not {"folder", "first_frame", "last_frame"} <= set(entry):
            raise DatasetError(f"{path}: {name}: needs folder, first_frame and last_frame")
        if not isinstance(entry["folder"], str):
            raise DatasetError(f"{path}: {name}.folder: expected a folder name (a string) under data_seq/, "
                               f"got {entry['folder']!r}")
        _check_component(entry["folder"], f"{path}: {name}.folder", "a folder under data_seq/")
        frame_range = (entry["first_frame"], entry["last_frame"])
        if any(isinstance(v, bool) or not isinstance(v, int) for v in frame_range) or not (
                1 <= frame_range[0] <= frame_range[1]):
            raise DatasetError(f"{path}: {name}: invalid frame range first_frame={frame_range[0]!r}, "
                               f"last_frame={frame_range[1]!r} (need integers 1 <= first_frame <= last_frame)")
    return data


def _check_component(value: str, where: str, what: str) -> None:
    if not _SAFE_COMPONENT.fullmatch(value):
        raise DatasetError(f"{where}: {value!r} is not usable as {what} (letters, digits and _ . + = -, "
                           "not starting with '.' or '-', no path separators)")


def load_dataset(root: str | Path, names: list[str] | None = None) -> list[Sequence]:
    """Index a UAV123-layout folder.

    Parameters
    ----------
    root : path-like
        Folder holding ``data_seq/`` and ``anno/``.
    names : list of str, optional
        Sequences to keep, in this order; default all, sorted by name.

    Raises
    ------
    DatasetError
        For a missing folder, annotation file or frame, a malformed
        annotation line, or an unknown sequence name.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: data folder {'is a file' if root.exists() else 'does not exist'}")
    for sub in ("data_seq", "anno"):
        if not (root / sub).is_dir():
            raise DatasetError(f"{root / sub}: missing folder (expected UAV123 layout: data_seq/ and anno/)")
    manifest = _manifest(root)
    if names is None:
        names = sorted(manifest)
    unknown = [n for n in names if n not in manifest]
    if unknown:
        raise DatasetError(f"{root}: unknown sequence(s) {', '.join(unknown)}; known: {', '.join(sorted(manifest))}")
    sequences = []
    for name in names:
        entry = manifest[name]
        anno_path = root / "anno" / f"{name}.txt"
        if not anno_path.exists():
            raise DatasetError(f"{anno_path}: annotation file missing")
        gt = read_boxes(anno_path)
        negative = np.flatnonzero((gt[:, 2] < 0) | (gt[:, 3] < 0))
        if negative.size:
            row = int(negative[0])
            raise DatasetError(f"{anno_path}:{row + 1}: box {','.join(f'{v:g}' for v in gt[row])} has a negative "
                               "width or height (a frame without the target is written NaN,NaN,NaN,NaN)")
        valid = np.flatnonzero(valid_box_mask(gt))
        if valid.size == 0:
            raise DatasetError(f"{anno_path}: no usable box (every line is NaN or has a zero size); "
                               f"sequence {name!r} cannot be initialised")
        folder = root / "data_seq" / entry["folder"]
        if not folder.is_dir():
            raise DatasetError(f"{folder}: frame folder missing for sequence {name!r}")
        first = entry["first_frame"]
        last = entry["last_frame"] if entry["last_frame"] is not None else first + len(gt) - 1
        if last - first + 1 != len(gt):
            raise DatasetError(f"{anno_path}: {len(gt)} boxes for {last - first + 1} frames ({first}..{last})")
        paths = tuple(folder / f"{i:06d}.jpg" for i in range(first, last + 1))
        seq = Sequence(name=name, frame_paths=paths, ground_truth=gt, anno_path=anno_path, first_frame=first)
        for i, p in enumerate(paths):
            if not p.is_file():
                raise DatasetError(f"{p}: frame missing (sequence {name!r}, frame {first + i})")
            _check_frame_tail(p, seq.where(i))
        _check_init_box(seq, int(valid[0]))
        sequences.append(seq)
    return sequences


def _check_frame_tail(path: Path, where: str) -> None:
    """The truncation check of :func:`check_jpeg_complete` on a file, reading only its first and last bytes."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(2)
            fh.seek(max(fh.seek(0, os.SEEK_END) - _JPEG_TAIL_BYTES, 0))
            tail = fh.read()
    except OSError as exc:
        raise DatasetError(f"{where}: cannot read image ({exc.strerror or exc})") from None
    check_jpeg_complete(head, tail, where)


def _check_init_box(seq: Sequence, index: int) -> None:
    """The box a tracker starts from must lie on its frame: refuse it here, naming the annotation line and frame."""
    frame = read_frame(seq.frame_paths[index], seq.where(index))
    try:
        check_box(seq.ground_truth[index], frame.shape[:2])
    except TrackerInputError as exc:
        raise DatasetError(f"{seq.anno_path}:{index + 1}: {exc} ({seq.where(index)})") from None
