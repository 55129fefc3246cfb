"""The Color Names table (pinned digest, fetching, the offline fallback) and the registry."""

import warnings

import numpy as np
import pytest
from scipy.io import savemat

from tracker import color_names, cpcf, create_tracker
from tracker.color_names import CN_TABLE_SHA256, fetch_cn_table, load_cn_table, table_digest
from tracker.errors import AssetError, AssetWarning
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
    assert TRACKER_NAMES == ("cpcf", "cpcf_reference", "cpcf_paper", "srdcf", "kcf", "fdsst", "staple", "bacf", "strcf",
                             "nanotrack", "csrt_opencv", "kcf_opencv", "mil")
    assert {"cpcf", "cpcf_reference", "cpcf_paper", "srdcf", "kcf", "fdsst", "staple", "bacf", "strcf", "nanotrack",
            "mil"} <= set(available_trackers())


@pytest.fixture
def unconfigured(tmp_path, monkeypatch):
    """No $UAVTRACK_CN_TABLE, an empty user cache, and a fresh per-process fetch/warn state."""
    monkeypatch.delenv(color_names.CN_TABLE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(color_names, "_AUTO_FETCH_ERROR", [])
    monkeypatch.setattr(cpcf, "_CN_MISSING_WARNED", False)
    return tmp_path


def test_absent_table_is_fetched_verified_and_cached(unconfigured, cn_table_path, monkeypatch):
    mat = unconfigured / "CNnorm.mat"
    savemat(mat, {"CNnorm": np.load(cn_table_path).astype(np.float64)})
    monkeypatch.setattr(color_names, "CN_TABLE_URL", mat.as_uri())
    with warnings.catch_warnings():
        warnings.simplefilter("error", AssetWarning)
        tracker = create_tracker("cpcf")
    assert tracker.features == ["gray", "fhog", "cn"]
    assert color_names.cache_path().parent.parent == unconfigured / "cache"
    np.testing.assert_array_equal(np.load(color_names.cache_path()), np.load(cn_table_path))


def test_offline_one_warning_line_then_gray_and_fhog(unconfigured, monkeypatch):
    monkeypatch.setattr(color_names, "CN_TABLE_URL", (unconfigured / "unreachable.mat").as_uri())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        trackers = [create_tracker("cpcf"), create_tracker("srdcf")]
    asset_warnings = [w for w in caught if issubclass(w.category, AssetWarning)]
    assert len(asset_warnings) == 1
    message = str(asset_warnings[0].message)
    assert "\n" not in message and "gray + fHOG" in message and "uavtrack assets fetch" in message
    assert not color_names.cache_path().exists()
    frames, gt = moving_target_sequence(n_frames=8)
    tracker = trackers[0]
    assert tracker.features == ["gray", "fhog"]
    tracker.initialize(frames[0], gt[0])
    boxes = np.array([tracker.update(f).box for f in frames[1:]])
    assert tracker.features == ["gray", "fhog"]
    assert centre_errors(boxes, gt[1:]).max() < 3.0


def test_configured_path_that_is_missing_is_an_error(unconfigured, monkeypatch):
    monkeypatch.setenv(color_names.CN_TABLE_ENV, str(unconfigured / "typo.npy"))
    with pytest.raises(AssetError, match="not found"):
        create_tracker("cpcf")


def test_features_drop_color_names_on_gray_frames(cn_table_path):
    tracker = create_tracker("cpcf", cn_table=np.load(cn_table_path))
    assert tracker.features == ["gray", "fhog", "cn"]
    frames, gt = moving_target_sequence(n_frames=2, gray=True)
    tracker.initialize(frames[0], gt[0])
    assert tracker.features == ["gray", "fhog"]


def test_cli_offline_prints_one_warning_line_and_records_the_features(tmp_path):
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    import cv2

    frames, gt = moving_target_sequence(n_frames=6)
    (tmp_path / "data" / "data_seq" / "toy").mkdir(parents=True)
    (tmp_path / "data" / "anno").mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(tmp_path / "data" / "data_seq" / "toy" / f"{i + 1:06d}.jpg"), f)
    np.savetxt(tmp_path / "data" / "anno" / "toy.txt", gt, fmt="%d", delimiter=",")
    env = {k: v for k, v in os.environ.items() if k != color_names.CN_TABLE_ENV}
    env.update(XDG_CACHE_HOME=str(tmp_path / "cache"), PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    code = ("import sys, tracker.color_names as c; c.CN_TABLE_URL = (sys.argv[1]); from sim.cli import main; "
            "raise SystemExit(main(['bench', '--data', sys.argv[2], '--trackers', 'cpcf', '--out', sys.argv[3], '--quiet']))")
    proc = subprocess.run([sys.executable, "-c", code, (tmp_path / "offline.mat").as_uri(), str(tmp_path / "data"),
                           str(tmp_path / "out")], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("uavtrack bench: warning: Color Names table"), proc.stderr
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["cpcf"]["features"] == ["gray", "fhog"]


# ---- the table's content, bounded downloads ---------------------------------------------------------------------

@pytest.mark.parametrize("make,match", [
    (lambda t: np.full_like(t, np.nan), r"holds NaN or infinite values \(32768 of 32768 rows, the first at row 0\)"),
    (lambda t: np.where(np.arange(len(t))[:, None] == 77, np.inf, t), r"NaN or infinite values \(1 of .* row 77\)"),
    (lambda t: np.zeros_like(t), r"feature 0 does not vary .*all-zero or constant table"),
    (lambda t: np.full_like(t, 0.1), r"does not vary"),
    (lambda t: t * 2, r"row \d+ has length 1\.9\d*, more than the 0\.9535 of a centred 11-name distribution"),
])
def test_a_table_whose_content_is_not_cnnorm_is_refused(tmp_path, cn_table_path, make, match):
    bad = make(np.load(cn_table_path)).astype(np.float32)
    p = tmp_path / "t.npy"
    np.save(p, bad)
    with pytest.raises(AssetError, match=match) as exc:
        load_cn_table(p)
    assert str(p) in str(exc.value) and "uavtrack assets fetch cn" in str(exc.value)
    with pytest.raises(AssetError, match=match):
        create_tracker("cpcf", cn_table=bad)  # an array is checked the same way: it never runs with features "cn"


def test_the_shared_table_rows_are_projected_distributions(cn_table_path):
    table = color_names.check_cn_table(np.load(cn_table_path), "shared")
    norms = np.linalg.norm(table.astype(np.float64), axis=1)
    # pure colour names sit exactly on the bound: |e_i - 1/11|^2 = 10/11
    assert norms.max() == pytest.approx(color_names.CN_ROW_NORM_MAX, abs=1e-6) and norms.min() > 0.2


def test_fetch_caps_the_download_at_the_table_size(tmp_path):
    dest = tmp_path / "cn.npy"
    with pytest.raises(AssetError, match=r"file:///dev/zero: more than the 2686976 bytes it can be"):
        fetch_cn_table(dest, url="file:///dev/zero")
    assert not dest.exists()


@pytest.mark.parametrize("url", ["notaurl", "http://[::1", "ftp://host/x.mat", "http://host:port/x"])
def test_fetch_refuses_what_is_not_a_url(tmp_path, url):
    with pytest.raises(AssetError, match="is not a URL"):
        fetch_cn_table(tmp_path / "cn.npy", url=url)


def test_fetch_into_an_existing_folder_stores_the_table_there_and_leaves_no_temporary(tmp_path, cn_table_path):
    mat = tmp_path / "CNnorm.mat"
    savemat(mat, {"CNnorm": np.load(cn_table_path).astype(np.float64)})
    folder = tmp_path / "assets"
    folder.mkdir()
    assert fetch_cn_table(folder, url=mat.as_uri()) == folder / "cn_table.npy"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["CNnorm.mat", "assets"]
    assert [p.name for p in folder.iterdir()] == ["cn_table.npy"]


def test_a_failed_store_leaves_no_temporary(tmp_path, cn_table_path, monkeypatch):
    mat = tmp_path / "CNnorm.mat"
    savemat(mat, {"CNnorm": np.load(cn_table_path).astype(np.float64)})

    def refuse(src, dst):
        raise OSError(28, "No space left on device", str(dst))

    monkeypatch.setattr(color_names.os, "replace", refuse)
    dest = tmp_path / "d" / "cn.npy"
    with pytest.raises(OSError, match="No space left"):
        fetch_cn_table(dest, url=mat.as_uri())
    assert list((tmp_path / "d").iterdir()) == []


@pytest.mark.parametrize("args,match", [
    (["nanotrack", "--url", "notaurl"], "NanoTrack weights: 'notaurl' is not a URL"),
    (["nanotrack", "--url", "http://[::1"], "NanoTrack weights: 'http://[::1' is not a URL"),
    (["cn", "--url", "file:///dev/zero"], "more than the 2686976 bytes it can be; nothing stored"),
    (["cn", "--url", "http://[::1"], "the Color Names table: 'http://[::1' is not a URL"),
])
def test_cli_fetch_bad_sources_are_one_line(tmp_path, capfd, args, match):
    from sim.cli import main

    assert main(["assets", "fetch", *args, "--dest", str(tmp_path / "d")]) == 2
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and err.startswith("uavtrack assets: error: ") and match in err, err
    assert not (tmp_path / "d").exists()
