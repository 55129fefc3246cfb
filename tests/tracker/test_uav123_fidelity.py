"""CPCF on the shared UAV123@10fps sequences: fidelity to MATLAB and accuracy."""

import json

import numpy as np
import pytest

from tracker import create_tracker
from tracker.benchmark import load_dataset, overlaps, read_boxes, score_sequence
from tracker.benchmark.runner import run_tracker


@pytest.fixture(scope="module")
def reference_runs(uav123_root, cn_table_path):
    """cpcf_reference over all six sequences, once for the module."""
    table = np.load(cn_table_path)
    runs = {}
    for seq in load_dataset(uav123_root):
        frames = seq.load_frames()
        runs[seq.name] = (seq, run_tracker(create_tracker("cpcf_reference", cn_table=table), frames, seq.ground_truth[0]))
    return runs


def test_all_six_sequences_present(reference_runs):
    assert sorted(reference_runs) == ["boat1", "building4", "person12_1", "truck4_1", "truck4_2", "wakeboard10"]


def test_boxes_agree_with_matlab(reference_runs, uav123_root):
    for name, (_, run) in reference_runs.items():
        ref = read_boxes(uav123_root / "reference_cpcf_matlab" / f"{name}.txt")
        iou = overlaps(run.boxes, ref)
        assert iou.mean() >= 0.90, f"{name}: mean IoU to MATLAB {iou.mean():.3f}"


def test_frame2_psrm_within_one_percent(reference_runs, uav123_root):
    for name, (_, run) in reference_runs.items():
        ref = np.loadtxt(uav123_root / "reference_cpcf_matlab" / f"{name}_psrm.txt")
        assert abs(run.scores[1] - ref[1]) <= 0.01 * abs(ref[1]), f"{name}: {run.scores[1]:.4f} vs {ref[1]:.4f}"


def test_default_cpcf_accuracy(reference_runs, uav123_root):
    from tracker.registry import DEFAULT_CPCF_VARIANT

    assert DEFAULT_CPCF_VARIANT == "reference"  # so these runs are the default tracker's
    scores = [score_sequence(run.boxes, seq.ground_truth) for seq, run in reference_runs.values()]
    assert np.mean([s.precision for s in scores]) >= 0.99
    assert np.mean([s.auc for s in scores]) >= 0.632


def test_matlab_reference_scores_as_documented(uav123_root):
    summary = json.loads((uav123_root / "reference_cpcf_matlab" / "summary.json").read_text())
    aucs = []
    for seq in load_dataset(uav123_root):
        ref = read_boxes(uav123_root / "reference_cpcf_matlab" / f"{seq.name}.txt")
        assert len(ref) == summary[seq.name]["frames"]
        aucs.append(score_sequence(ref, seq.ground_truth).auc)
    assert abs(np.mean(aucs) - 0.632) < 0.002
