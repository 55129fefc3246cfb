"""Offline evaluation on UAV123-layout folders (OTB one-pass evaluation)."""

from .dataset import Sequence, load_dataset, read_boxes
from .metrics import SequenceScore, center_errors, overlaps, score_sequence

__all__ = ["Sequence", "SequenceScore", "center_errors", "load_dataset", "overlaps", "read_boxes", "score_sequence"]
