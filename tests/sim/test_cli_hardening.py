"""`uavtrack run` against hostile input: one line on stderr and exit 2, no clobbered, escaped or lost runs."""

from __future__ import annotations

import csv
import inspect
import json
import os
import signal
import time

import pytest

import sim.loop.runner as runner_mod
from scenes import loader
from sim.cli import main
from sim.run_folder import default_run_dir, safe_path_name

from .child_progress import Child, last_stderr_line

CHASE_CAR = loader.SCENES_DIR / "chase_car.toml"


def _tiny_scene(tmp_path, *, name: str | None = None, subs: dict[str, str] | None = None):
    """chase_car at 160x120 with a small ground texture, written to ``tmp_path``; returns its path."""
    text = CHASE_CAR.read_text()
    subs = {"width = 640": "width = 160", "height = 480": "height = 120",
            "[environment]\n": "[environment]\ntexture_px = 256\n", **(subs or {})}
    for old, new in subs.items():
        assert old in text, old
        text = text.replace(old, new)
    if name is not None:
        text = f"name = {json.dumps(name)}\n" + text
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


def _write_scene(tmp_path, text: str, filename: str = "bad.toml"):
    path = tmp_path / filename
    path.write_text(text)
    return path


@pytest.fixture
def no_simulation(monkeypatch):
    """Fails the test if the CLI gets as far as building the closed loop."""
    def refuse(*args, **kwargs):
        raise AssertionError("the closed loop was built: the bad input was not refused up front")

    monkeypatch.setattr(runner_mod, "ClosedLoop", refuse)


def _run(capfd, *args):
    code = main(["run", *args])
    err = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    return code, err


def _refused(capfd, *args, names=()):
    code, err = _run(capfd, *args)
    assert code == 2, err
    assert len(err) == 1 and err[0].startswith("uavtrack run: error: "), err
    for name in names:
        assert name in err[0], (name, err[0])
    return err[0]


def test_limits_agree_with_the_simulator():
    from sim.seeds import MAX_SEED
    from sim.sensors.truth import GroundTruth

    assert loader.MAX_SEED == MAX_SEED
    assert inspect.signature(GroundTruth).parameters["visibility_size"].default == loader.TRUTH_RENDER_PX


_PATH = "[target.trajectory]\nwaypoints = [[0, 0], [50, 0]]\n"


@pytest.mark.parametrize("payload,what", [
    (bytes(range(256)) * 4, "not a UTF-8 text file"),
    ("seed = 3\n".encode("utf-16"), "UTF-16"),
    (("duration_s = 1e308\n" + _PATH).encode(), "duration_s"),
    (("seed = -1\n" + _PATH).encode(), "seed"),
    (b"[target.trajectory]\nwaypoints = [[5, 5], [5, 5], [5, 5]]\n", "target.trajectory.waypoints"),
    (("[camera]\nwidth = 16\nheight = 16\n" + _PATH).encode(), "camera.width"),
    (("a = " + "[" * 500 + "]" * 500 + "\n").encode(), "nest too deep"),
    (("[vehicle]\ninertia_kgm2 = [1e-300, 1e-300, 1e-300]\n" + _PATH).encode(), "vehicle.inertia_kgm2"),
    (("[flight.confidence]\npsrm_floor = 5.0\npsrm_full = 5.0\n" + _PATH).encode(), "flight.confidence: unknown key"),
    (("[vehicle]\nstart_pos_m = [1e6, 0.0, 12.0]\n" + _PATH).encode(), "vehicle.start_pos_m"),
    (("[vehicle]\nstart_pos_m = [300.0, 0.0, 12.0]\n" + _PATH).encode(), "outside the geofence"),
])
def test_bad_scene_files_are_one_line(tmp_path, capfd, no_simulation, payload, what):
    path = tmp_path / "bad.toml"
    path.write_bytes(payload)
    _refused(capfd, str(path), "--duration", "1", "--out", str(tmp_path / "o"), "--no-rrd", names=(str(path), what))
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args,what", [
    (["--seed", "-1"], "--seed must be an integer in [0, 2**63-1], got -1"),
    (["--seed", str(2**63)], "--seed must be an integer in [0, 2**63-1]"),
    (["--duration", "nan"], "--duration must be positive, at most 3600 s, got nan"),
    (["--duration", "inf"], "--duration must be positive, at most 3600 s, got inf"),
    (["--duration", "0"], "--duration must be positive"),
    (["--duration", "1e9"], "--duration must be positive, at most 3600 s"),
    (["--realtime", "--onboard-speed", "nan"], "--onboard-speed must be in (0, 100]"),
    (["--realtime", "--onboard-speed", "inf"], "--onboard-speed must be in (0, 100]"),
    (["--realtime", "--onboard-speed", "0"], "--onboard-speed must be in (0, 100]"),
    (["--realtime", "--onboard-speed", "-2"], "--onboard-speed must be in (0, 100]"),
    (["--onboard-speed", "2"], "--onboard-speed only applies with --realtime"),
    (["--rrd", "x.rrd", "--no-rrd"], "--rrd and --no-rrd contradict each other"),
    (["--no-rrd", "--log-every-frame"], "--log-every-frame only applies with a rerun log"),
    (["--log-scale", "0"], "--log-scale must be in (0, 1] (1: the camera's full size), got 0.0"),
    (["--log-scale", "1.5"], "--log-scale must be in (0, 1]"),
    (["--log-scale", "nan"], "--log-scale must be in (0, 1]"),
    (["--no-rrd", "--log-scale", "1"], "--log-scale only applies with a rerun log"),
    (["--duration", "0.01"], "--duration 0.01 s is shorter than one frame (0.03333 s at camera_hz 30)"),
    (["--bind", "0.0.0.0"], "--bind only applies with --serve-web"),
    (["--serve-web", "--bind", "localhost"], "--bind 'localhost': expected an IP address"),
    (["--serve-web", "--connect", "rerun+http://127.0.0.1:9876/proxy"], "--serve-web and --connect contradict"),
    (["--frames", "3"], "unrecognized arguments: --frames 3"),
])
def test_bad_arguments_are_one_line(tmp_path, capfd, no_simulation, args, what):
    _refused(capfd, "chase_car", *args, "--out", str(tmp_path / "o"), names=(what,))
    assert not (tmp_path / "o").exists()


def test_unusable_output_locations_are_refused_before_simulating(tmp_path, capfd, no_simulation):
    _refused(capfd, "chase_car", "--out", "/proc/x", "--no-rrd", names=("/proc/x: cannot create the run folder",))
    a_file = tmp_path / "f"
    a_file.write_text("x")
    _refused(capfd, "chase_car", "--out", str(a_file), names=(f"{a_file}: run folder must be a folder",))
    _refused(capfd, "chase_car", "--out", str(tmp_path / "o"), "--rrd", str(a_file / "r.rrd"),
             names=(str(a_file), "folder of --rrd"))
    assert not (tmp_path / "o").exists()


def test_existing_run_is_not_clobbered(tmp_path, capfd, no_simulation):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text('{"old": true}')
    (out / "notes.txt").write_text("mine")
    _refused(capfd, "chase_car", "--out", str(out), "--no-rrd",
             names=(str(out), "holds a previous run (summary.json)", "--overwrite"))
    assert (out / "summary.json").read_text() == '{"old": true}'
    rrd = tmp_path / "elsewhere.rrd"
    rrd.write_bytes(b"old log")
    _refused(capfd, "chase_car", "--out", str(tmp_path / "new"), "--rrd", str(rrd), names=("elsewhere.rrd",))
    inside = out / "mine.rrd"
    inside.write_bytes(b"old log")
    (out / "summary.json").unlink()
    _refused(capfd, "chase_car", "--out", str(out), "--rrd", str(inside), names=("holds a previous run (mine.rrd)",))
    assert rrd.read_bytes() == b"old log" and inside.read_bytes() == b"old log"


def test_scene_names_cannot_escape_the_runs_folder(tmp_path, capfd, no_simulation):
    path = _write_scene(tmp_path, 'name = "../../escaped"\n' + _PATH)
    _refused(capfd, str(path), "--no-rrd", names=(str(path), "name: '../../escaped' is not usable in a folder name"))
    # names that pass the loader are still reduced to one plain path component
    assert safe_path_name("../../escaped") == "escaped" and safe_path_name("my scene (v2)") == "my_scene_v2"
    assert safe_path_name("...") == "scene"
    root = tmp_path / "runs"
    out = default_run_dir(root, "a/../../b c", "cpcf", 7)
    assert out.parent == root and out.name.startswith("a_.._.._b_c-cpcf-7-")
    out.mkdir(parents=True)
    assert default_run_dir(root, "a/../../b c", "cpcf", 7) != out  # a second run in the same second


def test_frames_csv_is_passed_to_the_runner(tmp_path, monkeypatch):
    seen = {}

    class Stop(Exception):
        pass

    def streaming(cfg, options, observer=None, frames_csv=None):
        seen["frames_csv"] = frames_csv
        raise Stop

    monkeypatch.setattr(runner_mod, "ClosedLoop", streaming)
    out = tmp_path / "o"
    with pytest.raises(Stop):
        main(["run", "chase_car", "--out", str(out), "--no-rrd", "--quiet"])
    assert seen["frames_csv"] == out / "frames.csv"


# ---- the ones that need a (tiny) run --------------------------------------------------------------------------

rendering = pytest.mark.rendering


@rendering
def test_overwrite_replaces_the_previous_run_files(tmp_path, capfd):
    scene = _tiny_scene(tmp_path)
    out = tmp_path / "run"
    code, err = _run(capfd, str(scene), "--tracker", "oracle", "--duration", "0.2", "--out", str(out), "--quiet")
    assert code == 0, err
    first = (out / "summary.json").read_text()
    assert (out / "run.rrd").is_file()
    (out / "notes.txt").write_text("mine")
    _refused(capfd, str(scene), "--tracker", "oracle", "--duration", "0.1", "--out", str(out), "--no-rrd", "--quiet",
             names=("holds a previous run (summary.json, frames.csv, run.rrd)",))
    assert (out / "summary.json").read_text() == first
    code, err = _run(capfd, str(scene), "--tracker", "oracle", "--duration", "0.1", "--out", str(out), "--no-rrd",
                     "--quiet", "--overwrite")
    assert code == 0, err
    assert json.loads((out / "summary.json").read_text())["frames"] == 3
    assert not (out / "run.rrd").exists()  # the old log does not sit beside the new summary
    assert (out / "notes.txt").read_text() == "mine"  # only the run's own files are removed


@rendering
def test_largest_seed_runs(tmp_path, capfd):
    out = tmp_path / "run"
    code, err = _run(capfd, str(_tiny_scene(tmp_path)), "--seed", str(2**63 - 1), "--tracker", "oracle",
                     "--duration", "0.1", "--out", str(out), "--no-rrd", "--quiet")
    assert code == 0, err
    assert json.loads((out / "summary.json").read_text())["seed"] == 2**63 - 1


@rendering
def test_default_run_folder_is_built_from_a_sanitised_name(tmp_path, capfd, monkeypatch):
    scene = _tiny_scene(tmp_path, name="my scene (v2)")
    monkeypatch.chdir(tmp_path)
    code, err = _run(capfd, str(scene), "--tracker", "oracle", "--duration", "0.1", "--no-rrd", "--quiet")
    assert code == 0, err
    (run,) = (tmp_path / "runs").iterdir()
    assert run.name.startswith("my_scene_v2-oracle-7-") and (run / "summary.json").is_file()


@rendering
def test_signal_while_the_loop_is_built_stops_before_the_first_frame(tmp_path, capfd, monkeypatch):
    real = runner_mod.ClosedLoop

    class SignalledDuringConstruction(real):
        def __init__(self, *args, **kwargs):
            os.kill(os.getpid(), signal.SIGTERM)
            super().__init__(*args, **kwargs)

    SignalledDuringConstruction.__init__.__signature__ = inspect.signature(real.__init__)
    monkeypatch.setattr(runner_mod, "ClosedLoop", SignalledDuringConstruction)
    out = tmp_path / "run"
    code, err = _run(capfd, str(_tiny_scene(tmp_path)), "--tracker", "oracle", "--duration", "5", "--out", str(out),
                     "--no-rrd", "--quiet")
    assert code == 143, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["error"] == "interrupted" and summary["frames"] == 0


@rendering
def test_target_out_of_view_at_start_names_scene_and_frame(tmp_path, capfd):
    scene = _tiny_scene(tmp_path, subs={"start_tilt_deg = 40.0": "start_tilt_deg = -20.0"})  # looking at the sky
    # the runner starts the tracker on sim.sensors.truth.initial_box, which refuses a frame 0 with no target seen:
    # the scene is to blame, not the tracker, so this is no tracker failure
    _refused(capfd, str(scene), "--tracker", "mil", "--duration", "0.5", "--out", str(tmp_path / "o"),
             "--no-rrd", "--quiet", names=(str(scene), "frame 0 (t = 0 s)", "not in the camera's view"))
    assert not (tmp_path / "o" / "summary.json").exists()  # the run never started: no summary claims it did


@rendering
def test_sigint_mid_run_exits_130_with_partial_results(tmp_path):
    child = Child("run", str(_tiny_scene(tmp_path)), "--tracker", "oracle", "--duration", "60", "--out",
                  str(tmp_path / "run"), "--no-rrd")
    seen = child.wait_for_frames(30)
    child.proc.send_signal(signal.SIGINT)
    code, _, err = child.finish()
    assert code == 130, err
    assert last_stderr_line(err).startswith("uavtrack run: error: interrupted")
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["error"] == "interrupted" and seen <= summary["frames"] < 1800


@rendering
@pytest.mark.skipif("frames_csv" not in inspect.signature(runner_mod.ClosedLoop).parameters,
                    reason="this runner writes frames.csv only at the end of a run")
def test_sigkill_keeps_every_streamed_frame(tmp_path):
    out = tmp_path / "run"
    child = Child("run", str(_tiny_scene(tmp_path)), "--tracker", "oracle", "--duration", "60", "--out", str(out),
                  "--no-rrd")
    seen = child.wait_for_frames(60)
    child.proc.kill()
    child.finish()
    assert not (out / "summary.json").exists()
    with open(out / "frames.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]
    assert "t" in header and len(body) >= seen - 30  # at most a second of frames still buffered at the kill
    times = [float(r[header.index("t")]) for r in body]
    assert times == sorted(times) and times[0] == 0.0


@pytest.mark.parametrize("command", [["render", "chase_car", "--frames", "1", "--quiet"],
                                     ["export", "chase_car", "--frames", "1"]])
def test_render_and_export_check_their_output_first(tmp_path, capfd, no_simulation, monkeypatch, command):
    import sim.experiments.render as render_mod

    monkeypatch.setattr(render_mod, "render_sequence", lambda *a, **k: pytest.fail("rendered into a bad --out"))
    a_file = tmp_path / "f"
    a_file.write_text("x")
    code = main([*command, "--out", str(a_file)])
    err = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(err) == 1 and f"{a_file}: --out folder must be a folder" in err[0], err


def test_render_refuses_no_frames(capfd):
    assert main(["render", "chase_car", "--frames", "0", "--quiet"]) == 2
    assert capfd.readouterr().err.strip() == ("uavtrack render: error: argument --frames: must be in [1, 3600000] "
                                              "frames, got 0 (see 'uavtrack render --help')")


# ---- a run owns its folder -------------------------------------------------------------------------------------

_HOLD_LOCK = """
import sys
from pathlib import Path
from sim.run_folder import RunFolderLock
lock = RunFolderLock(Path(sys.argv[1]))
print("locked", flush=True)
sys.stdin.read()
"""


def test_a_second_run_into_a_busy_folder_is_refused(tmp_path, capfd, no_simulation):
    import subprocess
    import sys

    out = tmp_path / "run"
    out.mkdir()
    (out / "frames.csv").write_text("t\n0.0\n")  # the first run's frames, being written
    holder = subprocess.Popen([sys.executable, "-c", _HOLD_LOCK, str(out)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        for extra in ([], ["--overwrite"]):  # --overwrite must not delete a running run's files either
            _refused(capfd, "chase_car", "--out", str(out), "--no-rrd", *extra,
                     names=(str(out), "another run is writing into this folder"))
            assert (out / "frames.csv").read_text() == "t\n0.0\n"
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
        holder.stdout.close()
    # the holder is gone: the folder is free again, and holds a previous run
    _refused(capfd, "chase_car", "--out", str(out), "--no-rrd", names=("holds a previous run (frames.csv)",))


def test_default_run_folders_are_claimed_exclusively(tmp_path, monkeypatch):
    from sim import run_folder

    monkeypatch.setattr(run_folder.time, "strftime", lambda fmt: "20250101-000000")  # every run "in the same second"
    root = tmp_path / "runs"
    first = run_folder.claim_default_run_dir(root, "s", "cpcf", 1)
    second = run_folder.claim_default_run_dir(root, "s", "cpcf", 1)
    assert first.is_dir() and second.is_dir() and first != second and second.name.endswith("-2")


# ---- a full disk ------------------------------------------------------------------------------------------------

def test_a_failed_frames_csv_write_names_the_file_and_keeps_whole_rows(tmp_path):
    from tests.sim.test_record import _record, _row

    from sim.loop.record import RecordWriteError

    rec = _record(tmp_path)
    for k in range(3):
        rec.add(_row(k, [100, 100, 60, 40], [101, 100, 60, 40]))
    size = (tmp_path / "frames.csv").stat().st_size
    real = rec._csv._fh

    class FillsUp:  # takes part of the next row, then the disk is full
        def __init__(self):
            self.calls = 0

        def write(self, data):
            self.calls += 1
            if self.calls == 1:
                return real.write(data[: len(data) // 2])
            raise OSError(28, "No space left on device")

        def fileno(self):
            return real.fileno()

        def close(self):
            real.close()

    rec._csv._fh = FillsUp()
    with pytest.raises(RecordWriteError) as exc:
        rec.add(_row(3, [100, 100, 60, 40], [101, 100, 60, 40]))
    assert exc.value.filename == str(tmp_path / "frames.csv") and "No space left" in exc.value.strerror
    rec.close()
    assert (tmp_path / "frames.csv").stat().st_size == size  # the torn row is cut off
    assert len(rec) == 3 and rec.summary()["frames"] == 3  # the summary counts what frames.csv holds


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_failed_summary_write_names_the_file_and_leaves_no_partial_file(tmp_path):
    from tests.sim.test_record import _record

    rec = _record()
    (tmp_path / "summary.json.tmp").symlink_to("/dev/full")  # every write there fails with ENOSPC
    with pytest.raises(OSError) as exc:
        runner_mod.write_summary(rec, tmp_path)
    assert exc.value.filename == str(tmp_path / "summary.json") and exc.value.errno == 28
    assert sorted(os.listdir(tmp_path)) == []


# ---- the viewer ------------------------------------------------------------------------------------------------

@pytest.fixture
def an_rrd(tmp_path):
    path = tmp_path / "run.rrd"
    path.write_bytes(b"not really a log")
    return path


def test_view_without_a_display_is_one_line_pointing_at_web(an_rrd, capfd, monkeypatch):
    import subprocess

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    monkeypatch.setattr(subprocess, "call", lambda *a, **k: pytest.fail("started the native viewer"))
    assert main(["view", str(an_rrd)]) == 2
    err = capfd.readouterr().err.strip()
    assert err.count("\n") == 0 and "no display" in err and f"uavtrack view {an_rrd} --web" in err, err


def test_a_failing_native_viewer_is_one_line(an_rrd, capfd, monkeypatch):
    import subprocess

    def fails(cmd, stdout=None, stderr=None):
        stdout.write(b"INFO telemetry\n" * 18 + b"Error: Failed to open connection to X server\n")
        return 1

    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(subprocess, "call", fails)
    assert main(["view", str(an_rrd)]) == 2
    err = capfd.readouterr().err.strip()
    assert err.count("\n") == 0 and "exited with code 1: Error: Failed to open connection to X server" in err
    assert "--web" in err


@pytest.mark.parametrize("extra,bind", [([], "127.0.0.1"), (["--bind", "0.0.0.0"], "0.0.0.0")])
def test_view_web_binds_localhost_unless_asked(an_rrd, capfd, monkeypatch, extra, bind):
    import subprocess

    seen = {}

    def call(cmd, **kwargs):
        seen["cmd"] = cmd
        return 0

    monkeypatch.setattr(subprocess, "call", call)
    assert main(["view", str(an_rrd), "--web", *extra]) == 0
    cmd = seen["cmd"]
    assert cmd[1] == str(an_rrd) and "--web-viewer" in cmd and cmd[cmd.index("--bind") + 1] == bind


def test_bind_must_be_an_address(an_rrd, capfd):
    assert main(["view", str(an_rrd), "--web", "--bind", "example.com"]) == 2
    assert "--bind 'example.com': expected an IP address" in capfd.readouterr().err
    assert main(["view", str(an_rrd), "--bind", "0.0.0.0"]) == 2
    assert "--bind only applies with --web" in capfd.readouterr().err


def test_serve_web_binds_localhost_unless_asked(tmp_path, monkeypatch, no_simulation):
    import sim.web_viewer as web

    binds = []

    class Recorded(Exception):
        pass

    def server(bind):
        binds.append(bind)
        raise Recorded

    monkeypatch.setattr(web, "WebViewerServer", server)
    for extra in ([], ["--bind", "::"]):
        with pytest.raises(Recorded):
            main(["run", "chase_car", "--serve-web", *extra, "--no-rrd", "--out", str(tmp_path / "o"), "--quiet"])
    assert binds == ["127.0.0.1", "::"]


def _listening(port: int) -> list[str]:
    """Local addresses (IPv4, dotted) listening on TCP ``port``, from /proc/net/tcp."""
    found = []
    with open("/proc/net/tcp") as fh:
        for line in fh.readlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            ip_hex, port_hex = local.split(":")
            if int(port_hex, 16) == port and state == "0A":
                found.append(".".join(str(int(ip_hex[i:i + 2], 16)) for i in (6, 4, 2, 0)))
    return found


@pytest.mark.skipif(not os.path.exists("/proc/net/tcp"), reason="reads /proc/net/tcp")
def test_the_web_viewer_server_listens_on_localhost_only():
    import socket

    from sim.web_viewer import WebViewerServer

    def free_port():
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return s.getsockname()[1]

    grpc, web = free_port(), free_port()
    with WebViewerServer(grpc_port=grpc, web_port=web) as server:
        assert server.grpc_url == f"rerun+http://127.0.0.1:{grpc}/proxy"
        deadline = time.monotonic() + 20
        while not _listening(web) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _listening(grpc) == ["127.0.0.1"] and _listening(web) == ["127.0.0.1"]
    assert _listening(grpc) == [] and _listening(web) == []  # the wrapper and the binary are both gone


def _run_with_file_size_limit(tmp_path, limit_bytes: int, out):
    """``uavtrack run`` (tiny scene, oracle) in a child whose files may not grow past ``limit_bytes``.

    RLIMIT_FSIZE makes a write past the limit fail with EFBIG (Python ignores SIGXFSZ), as a full disk fails
    with ENOSPC; it needs neither root nor a small file system.
    """
    import resource
    import subprocess
    import sys

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    env = dict(os.environ, MESA_SHADER_CACHE_DISABLE="true")  # the limit is for the run's files
    return subprocess.run([sys.executable, "-m", "sim.cli", "run", str(_tiny_scene(tmp_path)), "--tracker", "oracle",
                           "--duration", "5", "--out", str(out), "--no-rrd", "--quiet"], preexec_fn=limit, env=env,
                          capture_output=True, text=True, timeout=300)


@rendering
def test_a_full_disk_ends_the_run_with_one_line_and_keeps_the_frames(tmp_path):
    out = tmp_path / "run"
    res = _run_with_file_size_limit(tmp_path, 12_000, out)
    assert res.returncode == 2, res.stderr
    err = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith(f"uavtrack run: error: {out / 'frames.csv'}: File too large"), err
    with open(out / "frames.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert all(len(r) == len(rows[0]) for r in rows) and (out / "frames.csv").read_bytes().endswith(b"\r\n")
    summary = json.loads((out / "summary.json").read_text())
    assert 0 < summary["frames"] == len(rows) - 1 < 150 and "frames.csv: File too large" in summary["error"]


@rendering
def test_a_disk_too_full_for_the_summary_says_what_is_kept(tmp_path):
    out = tmp_path / "run"
    res = _run_with_file_size_limit(tmp_path, 1300, out)  # the header and a row or two fit, a summary does not
    assert res.returncode == 2, res.stderr
    err = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and f"{out / 'summary.json'}: File too large: no summary written" in err[0], err
    assert f"frames recorded are kept in {out / 'frames.csv'}" in err[0]
    assert sorted(os.listdir(out)) == ["frames.csv"]  # no partial summary.json(.tmp)


@rendering
def test_two_runs_into_one_folder_the_second_is_refused(tmp_path, capfd):
    out = tmp_path / "run"
    scene = _tiny_scene(tmp_path)
    first = Child("run", str(scene), "--tracker", "oracle", "--duration", "60", "--out", str(out), "--no-rrd")
    try:
        first.wait_for_frames(5)
        _refused(capfd, str(scene), "--tracker", "oracle", "--duration", "0.2", "--out", str(out), "--no-rrd",
                 "--quiet", "--overwrite", names=(str(out), "another run is writing into this folder"))
    finally:
        first.proc.send_signal(signal.SIGINT)
        code, _, err = first.finish()
    assert code == 130, err
    with open(out / "frames.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == len(rows) - 1 and all(len(r) == len(rows[0]) for r in rows)  # no torn line


def test_a_model_mujoco_refuses_is_a_scene_error(monkeypatch):
    import sim.world.model as model_mod
    from scenes.loader import SceneError, load_scene

    class Refused:
        def compile(self):
            raise ValueError("Error: mass and inertia of moving bodies must be larger than mjMINVAL\n"
                             "Element name 'uav', id 27")

    monkeypatch.setattr(model_mod, "build", lambda *a, **k: (Refused(), None))
    with pytest.raises(SceneError, match=r"scene 'chase_car': MuJoCo cannot build the model: Error: mass and inertia "
                                         r"of moving bodies must be larger than mjMINVAL Element name 'uav', id 27$"):
        model_mod.World(load_scene("chase_car", {"environment.trees": 0, "environment.texture_px": 256}))


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_frames_csv_that_cannot_take_its_header_is_one_error_naming_it(tmp_path):
    from tests.sim.test_record import _record

    from sim.loop.record import RecordWriteError

    (tmp_path / "frames.csv").symlink_to("/dev/full")
    with pytest.raises(RecordWriteError) as exc:
        _record(tmp_path)
    assert exc.value.filename == str(tmp_path / "frames.csv") and exc.value.errno == 28
    assert not os.path.lexists(tmp_path / "frames.csv")
