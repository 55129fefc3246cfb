"""NanoTrack: pinned weights (find, verify, fetch), the one-line errors, and the adapter."""

import io
import shutil
import urllib.request

import numpy as np
import pytest

from sim.cli import main
from tracker import create_tracker, nanotrack
from tracker.errors import AssetError
from tracker.nanotrack import BACKBONE, HEAD, NANOTRACK_ENV, fetch_weights, resolve_weights, verify_weights

from .synthetic import centre_errors, moving_target_sequence


@pytest.fixture
def unconfigured(tmp_path, monkeypatch):
    """No $UAVTRACK_NANOTRACK, an empty user cache, nothing verified yet in this process."""
    monkeypatch.delenv(NANOTRACK_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(nanotrack, "_VERIFIED", {})
    return tmp_path


def _copy(src, dst):
    dst.mkdir(parents=True, exist_ok=True)
    for wf in (BACKBONE, HEAD):
        shutil.copy(src / wf.name, dst / wf.name)
    return dst


def test_shared_weights_match_the_pinned_digests(nanotrack_dir, unconfigured):
    backbone, head = verify_weights(nanotrack_dir)
    assert (backbone.name, head.name) == (BACKBONE.name, HEAD.name)


def test_missing_weights_are_one_line_naming_the_variable_and_the_command(unconfigured):
    with pytest.raises(AssetError) as err:
        verify_weights(unconfigured / "empty")
    message = str(err.value)
    assert "\n" not in message and NANOTRACK_ENV in message and "uavtrack assets fetch nanotrack" in message


def test_absent_and_offline_is_one_error_line(unconfigured, monkeypatch):
    def offline(url, timeout):
        raise OSError("no route to host")

    monkeypatch.setattr(urllib.request, "urlopen", offline)
    with pytest.raises(AssetError) as err:
        resolve_weights()
    message = str(err.value)
    assert "\n" not in message and "no route to host" in message and NANOTRACK_ENV in message
    assert not (nanotrack.cache_dir() / BACKBONE.name).exists()


def test_corrupt_weights_are_refused(nanotrack_dir, unconfigured):
    folder = _copy(nanotrack_dir, unconfigured / "bad")
    data = bytearray((folder / HEAD.name).read_bytes())
    data[1000] ^= 0xFF  # same size, different digest
    (folder / HEAD.name).write_bytes(bytes(data))
    with pytest.raises(AssetError, match=f"corrupt: .*{HEAD.name} has SHA-256"):
        verify_weights(folder)
    (folder / BACKBONE.name).write_bytes(b"truncated")
    with pytest.raises(AssetError, match="9 bytes"):
        verify_weights(folder)


def test_fetch_from_a_file_url_verifies_and_stores(nanotrack_dir, unconfigured):
    dest = fetch_weights(unconfigured / "dest", url=nanotrack_dir.as_uri())
    assert verify_weights(dest) == (dest / BACKBONE.name, dest / HEAD.name)


def test_fetch_refuses_content_with_the_wrong_digest(unconfigured):
    def opener(url, timeout):
        return io.BytesIO(b"not an onnx file")

    dest = unconfigured / "dest"
    with pytest.raises(AssetError, match="SHA-256 .* expected .*nothing stored"):
        fetch_weights(dest, url="https://example.invalid/models", opener=opener)
    assert not dest.exists() or not any(dest.iterdir())


def test_an_empty_environment_fills_the_cache_when_online(nanotrack_dir, unconfigured, monkeypatch):
    monkeypatch.setattr(nanotrack, "NANOTRACK_URL", nanotrack_dir.as_uri())
    backbone, _ = resolve_weights()
    assert backbone == nanotrack.cache_dir() / BACKBONE.name
    assert nanotrack.find_weights() == nanotrack.cache_dir()  # the next run finds the cache


def test_cli_fetch_stores_and_reports_a_bad_source_in_one_line(nanotrack_dir, unconfigured, capsys):
    assert main(["assets", "fetch", "nanotrack", "--url", nanotrack_dir.as_uri(),
                 "--dest", str(unconfigured / "d")]) == 0
    assert "verified" in capsys.readouterr().out
    (unconfigured / "src").mkdir()
    (unconfigured / "src" / BACKBONE.name).write_bytes(b"junk")
    assert main(["assets", "fetch", "nanotrack", "--url", (unconfigured / "src").as_uri(),
                 "--dest", str(unconfigured / "e")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "SHA-256" in err


def test_tracks_a_moving_target_deterministically(nanotrack_dir, monkeypatch):
    monkeypatch.setenv(NANOTRACK_ENV, str(nanotrack_dir))
    frames, gt = moving_target_sequence(n_frames=12, target_hw=(40, 40), velocity_xy=(2.0, 1.0))
    runs = []
    for _ in range(2):
        tracker = create_tracker("nanotrack")
        assert tracker.initialize(frames[0], gt[0]).box == tuple(gt[0])
        results = [tracker.update(f) for f in frames[1:]]
        runs.append((np.array([r.box for r in results]), np.array([r.score for r in results])))
    boxes, scores = runs[0]
    assert centre_errors(boxes, gt[1:]).max() < 4.0
    assert np.all((scores >= 0.0) & (scores <= 1.0)) and np.median(scores) > 0.5
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert tracker.deterministic


def test_fetch_caps_each_file_at_its_pinned_size(unconfigured):
    def endless(url, timeout):
        return io.BytesIO(b"\0" * (BACKBONE.size + 10))

    dest = unconfigured / "dest"
    with pytest.raises(AssetError, match=f"more than the {BACKBONE.size} bytes it can be; nothing stored"):
        fetch_weights(dest, url="https://example.invalid/models", opener=endless)
    assert not dest.exists()
