import cv2
import numpy as np
import pytest
from scipy.io import savemat

from tracker import create_tracker
from tracker.color_names import CN_TABLE_SHA256, fetch_cn_table, load_cn_table, table_digest
from tracker.errors import AssetError, TrackerUnavailableError
from tracker.opencv_peers import opencv_available
from tracker.registry import TRACKER_NAMES, available_trackers

from .synthetic import centre_errors, moving_target_sequence


def test_shared_table_matches_pinned_digest(cn_table_path):
    assert table_digest(load_cn_table(cn_table_path)) == CN_TABLE_SHA256


def test_fetch_verifies_and_stores(tmp_path, cn_table_path):
    mat = tmp_path / "CNnorm.mat"
    savemat(mat, {"CNnorm": np.load(cn_table_path).astype(np.float64)})
    dest = fetch_cn_table(tmp_path / "cache" / "cn.npy", url=mat.as_uri())
    np.testing.assert_array_equal(np.load(dest), np.load(cn_table_path))


def test_fetch_refuses_wrong_content(tmp_path):
    mat = tmp_path / "CNnorm.mat"
    savemat(mat, {"CNnorm": np.ones((32768, 10))})
    dest = tmp_path / "cn.npy"
    with pytest.raises(AssetError, match="SHA-256"):
        fetch_cn_table(dest, url=mat.as_uri())
    assert not dest.exists()


def test_load_rejects_wrong_shape(tmp_path):
    p = tmp_path / "t.npy"
    np.save(p, np.zeros((10, 10), np.float32))
    with pytest.raises(AssetError, match="shape"):
        load_cn_table(p)
    with pytest.raises(AssetError, match="not found"):
        load_cn_table(tmp_path / "missing.npy")


def test_registry_names():
    assert TRACKER_NAMES == ("cpcf", "cpcf_reference", "cpcf_paper", "srdcf", "csrt", "kcf", "mil")
    assert {"cpcf", "cpcf_reference", "cpcf_paper", "srdcf", "mil"} <= set(available_trackers())


def test_mil_tracks_with_one_based_boxes():
    # MIL samples from an RNG OpenCV does not let us seed, and about 1 run in 30 loses this target;
    # the adapter is judged on the best of three runs, each against the same 12 px bound.
    frames, gt = moving_target_sequence(n_frames=15, target_hw=(60, 60), velocity_xy=(1.0, 0.5))
    worst = []
    for _ in range(3):
        t = create_tracker("mil")
        assert t.initialize(frames[0], gt[0]).box == tuple(gt[0])
        boxes = np.array([t.update(f).box for f in frames[1:]])
        worst.append(centre_errors(boxes, gt[1:]).max())
    assert min(worst) < 12.0


@pytest.mark.parametrize("name", ["csrt", "kcf"])
def test_contrib_trackers_available_or_refused_with_package(name):
    if opencv_available(name):
        frames, gt = moving_target_sequence(n_frames=5, target_hw=(40, 40))
        t = create_tracker(name)
        t.initialize(frames[0], gt[0])
        assert np.all(np.isfinite(t.update(frames[1]).box))
    else:
        with pytest.raises(TrackerUnavailableError, match="opencv-contrib-python-headless"):
            create_tracker(name)
    assert cv2.__version__


def test_unseedable_peer_is_flagged():
    assert create_tracker("mil").deterministic is False
    assert create_tracker("cpcf", cn_table=None).deterministic is True
