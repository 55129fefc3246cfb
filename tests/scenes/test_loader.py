import subprocess
import sys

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
    ("[rates]\nphysics_hz = -5\n", r"rates\.physics_hz: -5 must be positive"),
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
