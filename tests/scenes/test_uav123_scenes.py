"""The UAV123-matched scenes (scenes/uav123): UAV123's camera, altitudes and target sizes, attributes declared."""

import numpy as np
import pytest

from benchmarks.realism import relative_sizes
from scenes.config import UAV123_ATTRIBUTES
from scenes.loader import SCENES_DIR, SceneError, list_scene_names, load_scene, resolve_scene_path

NAMES = list_scene_names("uav123")
FILES = sorted((SCENES_DIR / "uav123").glob("*.toml"))
MIN_ALTITUDE_M, MAX_ALTITUDE_M = 15.0, 60.0  # the altitudes the issue asks for (issue 28)


def _altitudes(cfg) -> list[float]:
    """Heights above the ground the chase aims for and starts at, m: the target's lowest and highest point
    plus each wanted height above it, and the start."""
    traj = cfg.target.trajectory
    heights = [w[2] for w in traj.waypoints if len(w) == 3] or [traj.altitude_m]
    above = [h for _, h in cfg.chase.height_profile] or [cfg.chase.standoff_height_m]
    return [lo + a for lo in (min(heights), max(heights)) for a in above] + [cfg.vehicle.start_pos_m[2]]


def test_at_least_eight_scenes_are_shipped_and_found_by_both_names():
    assert len(FILES) >= 8 and NAMES == sorted(f"uav123_{p.stem}" for p in FILES)
    assert set(NAMES) <= set(list_scene_names())  # `uavtrack scenes` lists them with the others
    for p in FILES:
        assert resolve_scene_path(f"uav123_{p.stem}") == p
        assert load_scene(f"uav123/{p.stem}").name == f"uav123_{p.stem}"


@pytest.mark.parametrize("name", NAMES)
def test_each_scene_flies_uav123s_camera_and_altitudes(name):
    cfg = load_scene(name)
    assert cfg.name == name
    assert (cfg.camera.width, cfg.camera.height) == (1280, 720)
    assert 70.0 <= cfg.camera.hfov_deg <= 90.0
    alts = _altitudes(cfg)
    assert MIN_ALTITUDE_M <= min(alts) and max(alts) <= MAX_ALTITUDE_M, alts
    assert max(alts) <= cfg.flight.safety.max_height_m
    assert cfg.target.kind in ("car", "person", "drone")
    assert cfg.attributes and set(cfg.attributes) <= set(UAV123_ATTRIBUTES)
    lo, hi = cfg.relative_size_pct
    assert 0.5 <= lo < hi <= 15.0


def test_the_declared_sizes_spread_over_uav123s_range():
    ranges = [load_scene(n).relative_size_pct for n in NAMES]
    assert min(lo for lo, _ in ranges) <= 1.2 and max(hi for _, hi in ranges) >= 12.0
    assert sum(hi <= 4.5 for _, hi in ranges) >= 4  # several small targets, like most of UAV123's clips
    kinds = {load_scene(n).target.kind for n in NAMES}
    assert kinds == {"car", "person", "drone"}


@pytest.mark.parametrize("name", NAMES)
def test_each_scenes_town_route_and_start_pass_the_checks_for_seeds_1_to_3(name):
    # The seed-dependent part of World's static build (sim.world.model._static_build): the town, the target's
    # route through it (raises if it meets a solid) and the start (raises inside a solid), without the model.
    from sim.seeds import stream
    from sim.world import models
    from sim.world.layout import build_town
    from sim.world.routes import scene_source, target_trajectory
    from sim.world.solids import Obstacles
    from sim.world.strike import check_start_position

    for seed in (1, 2, 3):
        cfg = load_scene(name, {"seed": seed})
        style = int(stream(seed, "target_look").integers(0, len(models.CAR_STYLES)))
        town = build_town(cfg.environment, stream(seed, "layout"), props_rng=stream(seed, "street_props"),
                          furniture=cfg.environment.street_furniture, n_styles=len(models.CAR_STYLES),
                          lookalike=(tuple(cfg.target.color), style) if cfg.target.kind == "car" else None)
        target_trajectory(cfg, town, stream(seed, "target_path"))
        check_start_position(cfg, Obstacles.of_town(town), scene_source(cfg))


@pytest.mark.parametrize("attributes,match", [
    (["fast motion", "motion blur"], r"attributes: .*must name each attribute once, from: scale variation"),
    (["fast motion", "fast motion"], r"attributes: .*must name each attribute once"),
    ([3], r"attributes\[0\]: expected a string"),
])
def test_attributes_outside_uav123s_list_are_refused(attributes, match):
    with pytest.raises(SceneError, match=match):
        load_scene("uav123_car_fast", {"attributes": attributes})


@pytest.mark.parametrize("value", [[5.0], [5.0, 2.0], [0.0, 2.0], [1.0, 120.0]])
def test_a_relative_size_range_must_be_low_high_in_percent(value):
    with pytest.raises(SceneError, match=r"relative_size_pct: .*must be \[\] \(not declared\) or \[low, high\] %"):
        load_scene("uav123_car_fast", {"relative_size_pct": value})


def test_relative_sizes_are_the_square_root_of_the_box_area_over_the_images():
    boxes = np.array([[10.0, 20.0, 96.0, 96.0], [1.0, 1.0, 9.6, 960.0], [np.nan] * 4])
    size = relative_sizes(boxes, 1280, 720)
    assert np.allclose(size[:2], [10.0, 10.0]) and np.isnan(size[2])


@pytest.mark.rendering
def test_the_first_frame_flown_shows_the_target_at_its_declared_size():
    from sim.loop.runner import ClosedLoop, RunOptions

    cfg = load_scene("uav123_person_far")

    class First:
        box = None

        def on_frame(self, row, bgr, result):
            if row.k == 0:
                First.box = row.truth_box.copy()
                assert bgr.shape == (720, 1280, 3)

        def on_event(self, event):
            pass

        def close(self, error=None):
            pass

    rec = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=1 / cfg.rates.camera_hz, tracker_process=False),
                     observer=First()).run()
    assert rec.error is None and First.box is not None
    size = relative_sizes(First.box, 1280, 720)[0]
    lo, hi = cfg.relative_size_pct
    assert lo <= size <= hi, size
