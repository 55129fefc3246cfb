import subprocess
import sys
from pathlib import Path

import pytest

from scenes.config import SceneConfig
from scenes.loader import SceneError, list_scene_names, load_scene


def test_shipped_scenes_load():
    names = list_scene_names()
    assert {"chase_car", "person_walk", "drone_chase"} <= set(names)
    for name in names:
        cfg = load_scene(name)
        assert isinstance(cfg, SceneConfig) and cfg.name == name


def _write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text,match", [
    ("[camera]\nwidht = 10\n", r"camera\.widht: unknown key"),
    ("[camera]\nwidth = 'big'\n", r"camera\.width: expected an integer"),
    ("[camera]\nwidth = 9000\n", r"camera\.width: 9000 must be in"),
    ("[rates]\nphysics_hz = -5\n", r"rates\.physics_hz: -5 must be in \(0, 20000\] Hz"),
    ("[rates]\nphysics_hz = 500\ncontrol_hz = 100\ncamera_hz = 30\n", r"rates\.camera_hz: 30 Hz does not divide"),
    ("[rates]\nphysics_hz = 500\ncontrol_hz = 120\n", r"rates\.control_hz: 120 Hz does not divide"),
    ("[target]\nkind = 'tank'\n", r"target\.kind: 'tank' is not one of"),
    ("[target.trajectory]\nwaypoints = [[0, 0]]\n", r"target\.trajectory\.waypoints: need at least 2"),
    ("[vehicle]\nstart_pos_m = [0, 0]\n", r"vehicle\.start_pos_m: expected 3 values"),
    ("[environment]\nshadows = true\n", r"environment\.shadows: True is not one of"),
    ("seed = 1.5\n", r"seed: expected an integer"),
    ("[camera\n", r"invalid TOML"),
])
def test_errors_name_file_and_key(tmp_path, text, match):
    base = "[target.trajectory]\nwaypoints = [[0, 0], [10, 0]]\n" if "waypoints" not in text else ""
    p = _write(tmp_path, text + ("\n" + base if base and "[target.trajectory]" not in text else ""))
    with pytest.raises(SceneError, match=match) as exc:
        load_scene(p)
    assert str(p) in str(exc.value)


def test_unknown_scene_lists_known():
    with pytest.raises(SceneError, match="known scenes: .*chase_car"):
        load_scene("no_such_scene")


def test_overrides_by_key_path():
    cfg = load_scene("chase_car", {"camera.width": 320, "environment.trees": 3})
    assert cfg.camera.width == 320 and cfg.environment.trees == 3
    with pytest.raises(SceneError, match="camera.zoom: unknown key"):
        load_scene("chase_car", {"camera.zoom": 2})


def test_a_partial_prior_table_keeps_the_kinds_other_values():
    default = load_scene("chase_car").flight.prior.car
    car = load_scene("chase_car", {"flight.prior.car.size_m": 5.0}).flight.prior.car
    assert car.size_m == 5.0 and default.size_m != 5.0
    assert (car.min_size_m, car.max_speed_mps, car.max_accel_mps2) == \
        (default.min_size_m, default.max_speed_mps, default.max_accel_mps2)


def test_cli_bad_scene_exits_2_with_one_line(tmp_path):
    p = _write(tmp_path, "[camera]\nwidth = -3\n")
    res = subprocess.run([sys.executable, "-m", "sim.cli", "render", str(p), "--frames", "1", "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "camera.width" in res.stderr and str(p) in res.stderr and "Traceback" not in res.stderr
    assert res.stderr.strip().count("\n") == 0


def test_cli_scenes_lists_one_line_each():
    res = subprocess.run([sys.executable, "-m", "sim.cli", "scenes"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0
    lines = res.stdout.strip().splitlines()
    assert len(lines) == len(list_scene_names()) and all("INVALID" not in line for line in lines)


_PATH = "[target.trajectory]\nwaypoints = [[0, 0], [50, 0]]\n"


@pytest.mark.parametrize("text,match", [
    ("duration_s = 1e308\n" + _PATH, r"duration_s: 1e\+308 must be in \(0, 3600\] s"),
    ("duration_s = 3600.5\n" + _PATH, r"duration_s: 3600\.5 must be in"),
    ("seed = -1\n" + _PATH, r"seed: -1 must be in \[0, 2\*\*63-1\]"),
    (f"seed = {2**63}\n" + _PATH, r"seed: 9223372036854775808 must be in \[0, 2\*\*63-1\]"),
    ("[target.trajectory]\nwaypoints = [[5, 5], [5, 5], [5, 5]]\n",
     r"target\.trajectory\.waypoints: the path through them is 0 m long"),
    ("[target.trajectory]\nclosed = false\nwaypoints = [[1, 2, 3], [1, 2, 3.01]]\n",
     r"target\.trajectory\.waypoints: the path through them is 0\.01 m long"),
    ("[target.trajectory]\nwaypoints = [[0, 0], [1e9, 0]]\n", r"target\.trajectory\.waypoints: .* within \+-10000 m"),
    ("[target.trajectory]\nwaypoints = [[0, 0], [50, 0]]\nspeed_profile = [[0, 1e6]]\n",
     r"target\.trajectory\.speed_profile: .* speeds in \[0, 100\] m/s"),
    ("[target.trajectory]\nkind = 'random_walk'\ncruise_speed_mps = 1e6\n", r"cruise_speed_mps: 1000000\.0 must be in"),
    ("[camera]\nwidth = 16\nheight = 16\n" + _PATH, r"camera\.width: 16 must be in \[160, 4096\] px .*160x120 ground-truth"),
    ("[camera]\nwidth = 320\nheight = 100\n" + _PATH, r"camera\.height: 100 must be in \[120, 4096\] px"),
    ("[rates]\nphysics_hz = 1000000000\n" + _PATH, r"rates\.physics_hz: 1000000000 must be in"),
    ("name = '../../escaped'\n" + _PATH, r"name: '\.\./\.\./escaped' is not usable in a folder name"),
    ("name = 'a\"b'\n" + _PATH, r"name: 'a\"b' is not usable"),
    ("name = '.hidden'\n" + _PATH, r"name: '\.hidden' is not usable"),
])
def test_hostile_values_name_file_and_key(tmp_path, text, match):
    p = _write(tmp_path, text)
    with pytest.raises(SceneError, match=match) as exc:
        load_scene(p)
    assert str(exc.value).startswith(f"{p}: ")


def test_cameras_at_the_truth_render_size_and_plain_names_load(tmp_path):
    cfg = load_scene(_write(tmp_path, "name = 'my scene (v2)'\nseed = 9223372036854775807\n[camera]\nwidth = 160\n"
                                      "height = 120\n" + _PATH))
    assert (cfg.camera.width, cfg.camera.height, cfg.name, cfg.seed) == (160, 120, "my scene (v2)", 2**63 - 1)


@pytest.mark.parametrize("payload,match", [
    (bytes(range(256)) * 3, r"not a UTF-8 text file \(byte 0x80 at offset 128\)"),
    ("seed = 3\n".encode("utf-16"), "file is UTF-16 text; TOML files must be UTF-8"),
    ("seed = 3\n".encode("utf-16-le"), r"contains NUL bytes \(UTF-16 without a byte-order mark\?\)"),
])
def test_binary_and_utf16_files_are_refused(tmp_path, payload, match):
    p = tmp_path / "s.toml"
    p.write_bytes(payload)
    with pytest.raises(SceneError, match=match) as exc:
        load_scene(p)
    assert str(exc.value).startswith(f"{p}: ")


def test_utf8_byte_order_mark_is_accepted(tmp_path):
    p = tmp_path / "s.toml"
    p.write_bytes(("\ufeffseed = 3\n" + _PATH).encode("utf-8"))
    assert load_scene(p).seed == 3


def test_unreadable_scene_path_is_a_scene_error(tmp_path):
    (tmp_path / "d.toml").mkdir()
    with pytest.raises(SceneError, match=r"d\.toml: scene not found"):
        load_scene(tmp_path / "d.toml")


# ---- every number has a range a real vehicle, camera, town or tracker could have ------------------------------

def _numeric_fields(cls=SceneConfig, prefix=""):
    """(key path, type, default) of every number or vector of numbers a scene can set."""
    import dataclasses
    import typing

    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp, path = hints[f.name], prefix + f.name
        if dataclasses.is_dataclass(tp):
            yield from _numeric_fields(tp, path + ".")
        elif tp in (int, float) or typing.get_origin(tp) is tuple:
            yield path, tp


def test_every_number_has_a_range():
    from scenes.loader import _RANGES

    covered = {path for path, _, _ in _RANGES}
    missing = [path for path, _ in _numeric_fields() if path not in covered]
    assert not missing, f"numbers without a range in scenes.loader._RANGES: {missing}"


def _far(tp, sign: int):
    """A value of ``tp``'s shape far outside any physical range (sign +1 or -1)."""
    import typing

    big_int, big = sign * 2**64, sign * 1e12
    if tp is int:
        return big_int
    if tp is float:
        return big
    args = typing.get_args(tp)
    if len(args) == 2 and args[1] is Ellipsis:  # variable length: one entry, itself far out
        inner = typing.get_args(args[0])
        return [[0.0] + [big] * (len(inner) - 1)] * 2 if inner else [big]
    return [big] * len(args)


@pytest.mark.parametrize("sign", [1, -1])
def test_every_number_is_bounded_on_both_sides(sign):
    accepted = []
    for path, tp in _numeric_fields():
        value = _far(tp, sign)
        try:
            load_scene("chase_car", {path: value})
        except SceneError as exc:
            assert f": {path}" in str(exc) or f"{path}[" in str(exc), (path, str(exc))
        else:
            accepted.append(path)
    assert not accepted, f"accepted far out of range: {accepted}"


_CHASE = str(Path(__file__).resolve().parents[2] / "scenes" / "chase_car.toml")


@pytest.mark.parametrize("overrides,match", [
    ({"vehicle.inertia_kgm2": [1e-300, 1e-300, 1e-300]}, r"vehicle\.inertia_kgm2: .* each must be in \[1e-05, 10\]"),
    ({"vehicle.inertia_kgm2": [0.01, 0.01, 0.05]}, r"vehicle\.inertia_kgm2: .*z moment exceeds the sum of the other two"),
    # the confidence ramps moved into the trackers' own parameters (tracker/confidence.py): the table is gone
    ({"flight.confidence.psrm_floor": 5.0, "flight.confidence.psrm_full": 5.0}, r"flight\.confidence: unknown key"),
    ({"vehicle.start_pos_m": [1e6, 0.0, 12.0]}, r"vehicle\.start_pos_m: .* each must be in \[-10000, 10000\] m"),
    ({"vehicle.start_pos_m": [200.0, 0.0, 12.0]}, r"vehicle\.start_pos_m: .* outside the geofence: .* \+-100 m"),
    ({"vehicle.start_pos_m": [0.0, 0.0, 90.0]}, r"vehicle\.start_pos_m: .* start height must be in \(0\.5, 80\] m"),
    ({"flight.safety.geofence_margin_m": 100.0, "environment.blocks": 1, "environment.block_size_m": 15.0},
     r"flight\.safety\.geofence_margin_m: 100 m leaves no room"),
    ({"gimbal.start_tilt_deg": 95.0}, r"gimbal\.start_tilt_deg: 95\.0 must be in \[-90, 90\] deg"),
    ({"gimbal.start_tilt_deg": 60.0, "gimbal.tilt_range_deg": [-20.0, 45.0]},
     r"gimbal\.start_tilt_deg: 60 deg is outside gimbal\.tilt_range_deg \[-20, 45\]"),
    ({"flight.prior.car.min_size_m": 5.0}, r"flight\.prior\.car\.min_size_m: 5 m exceeds size_m 4\.4 m"),
    ({"target.trajectory.waypoints": [[0.0, 0.0], [500.0, 0.0]]},
     r"target\.trajectory\.waypoints: \[500\.0, 0\.0\] is outside the town's ground"),
    ({"target.trajectory.waypoints": [[0.0, 0.0, 10.0], [50.0, 0.0, 900.0]]},
     r"target\.trajectory\.waypoints: \[50\.0, 0\.0, 900\.0\]: heights must be in \[0, 500\] m"),
    ({"duration_s": 0.01}, r"duration_s: 0\.01 s is shorter than one frame \(0\.03333 s at camera_hz 30\)"),
])
def test_values_that_no_real_scene_has(overrides, match):
    with pytest.raises(SceneError, match=match) as exc:
        load_scene(_CHASE, overrides)
    assert str(exc.value).startswith(f"{_CHASE}: ")


@pytest.mark.parametrize("text", ["a = " + "[" * 500 + "]" * 500 + "\n",  # tomllib itself recurses too deep
                                  "a = " + "[" * 40 + "]" * 40 + "\n",  # parses, but nests far beyond any scene
                                  "a" + ".a" * 2000 + " = 1\n"])  # dotted keys parse flat, then nest 2001 tables
def test_deeply_nested_files_are_refused(tmp_path, text):
    p = _write(tmp_path, text)
    with pytest.raises(SceneError, match=r"nest .*deep") as exc:
        load_scene(p)
    assert str(exc.value).startswith(f"{p}: ") and len(str(exc.value)) < 300


@pytest.mark.parametrize("overrides,match", [
    ({"onboard.cost_ms": -5.0}, r"onboard\.cost_ms: -5\.0 must be in \[0, 60000\] ms \(0 = calibrate"),
    ({"onboard.timing": "realtime"}, r"onboard\.timing: 'realtime' is not one of 'fixed' \| 'compute' \| 'measured'"),
    ({"onboard.speed_factor": 0.0}, r"onboard\.speed_factor: 0\.0 must be in \(0, 100\]"),
    ({"onboard.speed_factor": 200.0}, r"onboard\.speed_factor: 200\.0 must be in \(0, 100\]"),
    ({"onboard.transport_ms": -1.0}, r"onboard\.transport_ms: -1\.0 must be in \[0, 10000\] ms"),
    ({"onboard.calibration_frames": 0}, r"onboard\.calibration_frames: 0 must be in \[1, 1000\] frames"),
    ({"onboard.calibration_warmup": -1}, r"onboard\.calibration_warmup: -1 must be in \[0, 1000\] frames"),
    ({"onboard.cost": 3.0}, r"onboard\.cost: unknown key \(known: timing, speed_factor, cost_ms"),
])
def test_bad_onboard_values_are_refused_in_one_line_naming_the_key(overrides, match):
    with pytest.raises(SceneError, match=match) as exc:
        load_scene(_CHASE, overrides)
    assert str(exc.value).startswith(f"{_CHASE}: ") and "\n" not in str(exc.value)


def test_the_onboard_section_defaults_to_fixed_timing_and_loads_from_a_file(tmp_path):
    assert load_scene(_CHASE).onboard.timing == "fixed"
    p = tmp_path / "s.toml"
    p.write_text(Path(_CHASE).read_text() + '\n[onboard]\ntiming = "compute"\nspeed_factor = 8\ncost_ms = 4.5\n'
                 'transport_ms = 10\n')
    o = load_scene(p).onboard
    assert (o.timing, o.speed_factor, o.cost_ms, o.transport_ms) == ("compute", 8.0, 4.5, 10.0)
