"""``--set KEY.PATH=VALUE`` parsing and ``uavtrack scenes show``: resolved scenes as TOML that load back to the same config."""

from __future__ import annotations

import dataclasses
import tomllib

import pytest

from scenes.config import SceneConfig
from scenes.loader import SCENES_DIR, SceneError, list_scene_names, load_scene, scene_file, scene_from_dict
from scenes.overrides import parse_assignment, parse_assignments
from scenes.toml_out import dumps
from sim.cli import main
from sim.commands.scenes import show_scene


@pytest.mark.parametrize("name", list_scene_names())
def test_every_shipped_scene_prints_as_toml_that_loads_back_to_the_same_config(name):
    cfg = load_scene(name)
    text = show_scene(name, {})
    assert scene_from_dict(tomllib.loads(text), "<printed>") == cfg
    # every field of every table is written, defaults included
    data = tomllib.loads(text)
    for f in dataclasses.fields(SceneConfig):
        assert f.name in data, f.name


def test_overrides_apply_and_round_trip():
    sets = parse_assignments(["camera.width=320", "vehicle.start_pos_m=[-14.0, -21.75, 20.0]",
                              'flight.chase.mode="orbit"', "camera.width=352"])
    assert sets == {"vehicle.start_pos_m": [-14.0, -21.75, 20.0], "flight.chase.mode": "orbit", "camera.width": 352}
    cfg = load_scene("chase_car", sets)
    assert (cfg.camera.width, cfg.vehicle.start_pos_m, cfg.flight.chase.mode) == (352, (-14.0, -21.75, 20.0), "orbit")
    assert scene_from_dict(tomllib.loads(show_scene("chase_car", sets)), "<printed>") == cfg


def test_a_table_valued_set_merges_into_the_scene_table_instead_of_replacing_it():
    # issue 27: disturbances={gust_std_mps=1.0} on vibration used to drop the imbalance (120 -> 0) and the
    # compliant mount (true -> false), every key the table did not name falling back to its default
    base = load_scene("vibration")
    assert base.disturbances.imbalance_gmm == 120.0 and base.disturbances.mount_compliant
    sets = parse_assignments(["disturbances={gust_std_mps=1.0}"])
    assert sets == {"disturbances.gust_std_mps": 1.0}
    want = dataclasses.replace(base.disturbances, gust_std_mps=1.0)
    assert load_scene("vibration", sets).disturbances == want
    # a table handed to the loader itself (a sweep's grid value, the environment's overrides) merges too
    table = {"disturbances": {"gust_std_mps": 1.0}}
    assert load_scene("vibration", table).disturbances == want
    assert table == {"disturbances": {"gust_std_mps": 1.0}}  # the caller's value is left as it was
    # nested tables merge recursively
    nested = load_scene("chase_car", parse_assignments(["flight={chase={mode=\"orbit\"}}"]))
    chase = load_scene("chase_car")
    assert nested.flight == dataclasses.replace(chase.flight, chase=dataclasses.replace(chase.flight.chase,
                                                                                         mode="orbit"))


@pytest.mark.parametrize("args, width, height", [
    (["camera.width=480", "camera={height=240}"], 480, 240),  # issue 27: flew 640 x 240, recorded width 480
    (["camera.width=480", "camera={width=320, height=240}"], 320, 240),  # the later key wins
    (["camera={width=320, height=240}", "camera.width=480"], 480, 240),
    (["camera={height=240}", "camera={}"], 640, 240),  # an empty table changes nothing
])
def test_sets_apply_in_order_and_the_recorded_overrides_are_what_flies(args, width, height):
    sets = parse_assignments(args)  # what the run flies with, and what its summary.json records
    cfg = load_scene("chase_car", sets)
    assert (cfg.camera.width, cfg.camera.height) == (width, height)
    assert all(not isinstance(v, dict) or not v for v in sets.values())  # leaf key paths only
    expected = {"camera.width": width} if width != 640 else {}
    assert {k: v for k, v in sets.items() if k != "camera"} == {**expected, "camera.height": height}
    # the record alone, applied key by key, gives the same scene
    assert load_scene("chase_car", dict(sets)) == cfg


def test_a_table_set_with_a_key_that_is_not_a_name_is_refused_in_one_line():
    with pytest.raises(SceneError, match=r"--set camera=\{\"a\.b\"=1\}: camera: table key 'a\.b' is not a name"):
        parse_assignments(['camera={"a.b"=1}'])
    with pytest.raises(SceneError, match="seed"):
        load_scene("chase_car", parse_assignments(["seed={}"]))


def test_the_emitter_escapes_strings_and_keeps_floats_exact():
    base = load_scene("chase_car")
    cfg = dataclasses.replace(base, description='quote " back\\slash\ttab\nline \x7f é',
                              environment=dataclasses.replace(base.environment, haze=0.1 + 0.2))
    back = scene_from_dict(tomllib.loads(dumps(cfg)), "<printed>")
    assert back == cfg and back.environment.haze == 0.1 + 0.2 != 0.3


@pytest.mark.parametrize("arg,message", [
    ("camera.width", "--set camera.width: expected KEY.PATH=VALUE"),
    ("camera..width=3", "'camera..width' is not a dotted key path"),
    ("flight.chase.mode=orbit", "flight.chase.mode: 'orbit' is not a TOML value (a string needs quotes: "
                                "flight.chase.mode='\"orbit\"')"),
    ("camera.width=3\nseed = 4", "camera.width: '3\\nseed = 4' is not a single TOML value"),
])
def test_malformed_assignments_are_refused_naming_the_argument(arg, message):
    with pytest.raises(SceneError) as exc:
        parse_assignment(arg)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def _one_line(capfd):
    err = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1, err
    return err[0]


def test_scenes_show_prints_the_resolved_scene(capfd):
    assert main(["scenes", "show", "occlusion", "--set", "camera.width=320"]) == 0
    out = capfd.readouterr().out
    assert out.startswith("# occlusion: ") and "with --set camera.width=320" in out
    assert scene_from_dict(tomllib.loads(out), "<printed>") == load_scene("occlusion", {"camera.width": 320})


@pytest.mark.parametrize("args,names", [
    (["--set", "camera.widht=320"], ["camera.widht", "unknown key"]),
    (["--set", "camera.width=20"], ["camera.width", "must be in [160, 4096]"]),
    (["--set", "camera.width=wide"], ["camera.width", "not a TOML value"]),
    (["--set", 'camera.width="320"'], ["camera.width", "expected an integer"]),
])
def test_scenes_show_refuses_bad_overrides_in_one_line(capfd, args, names):
    assert main(["scenes", "show", "chase_car", *args]) == 2
    line = _one_line(capfd)
    assert line.startswith("uavtrack scenes: error: ") and all(n in line for n in names), line


@pytest.mark.rendering
def test_a_run_records_its_scene_file_and_digest(tmp_path, capfd):
    # issue 27: a run of a file written by `scenes show vibration --set ...` recorded the scene as vibration with
    # overrides {}: its summary now names the file and its SHA-256, which tells that file from the shipped scene
    import hashlib
    import json

    small = ["camera.width=160", "camera.height=120", "environment.texture_px=256"]
    sets = [a for s in [*small, "disturbances={gust_std_mps=1.0}"] for a in ("--set", s)]
    assert main(["scenes", "show", "vibration", *sets]) == 0
    scene = tmp_path / "gusty.toml"
    scene.write_text(capfd.readouterr().out)
    out = tmp_path / "run"
    assert main(["run", str(scene), "--tracker", "oracle", "--duration", "0.1", "--no-rrd", "--out", str(out),
                 "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["scene"], summary["overrides"]) == ("vibration", {})  # as before: the name the file keeps
    assert summary["scene_file"] == {"path": str(scene.resolve()),
                                     "sha256": hashlib.sha256(scene.read_bytes()).hexdigest()}
    shipped = scene_file("vibration")  # what a run of the shipped scene records
    assert shipped == {"path": str((SCENES_DIR / "vibration.toml").resolve()),
                       "sha256": hashlib.sha256((SCENES_DIR / "vibration.toml").read_bytes()).hexdigest()}
    assert shipped["sha256"] != summary["scene_file"]["sha256"]
