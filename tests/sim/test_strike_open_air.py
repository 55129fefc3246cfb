"""Open air gives no false strike: the oracle flies every shipped scene's first seconds and strikes nothing."""

import pytest

from scenes.loader import list_scene_names, load_scene
from sim.loop.runner import ClosedLoop, RunOptions

SMALL = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256}
SECONDS = 4.0  # flown of each scene, s


@pytest.mark.rendering
@pytest.mark.parametrize("scene", list_scene_names())
def test_the_oracle_flies_each_shipped_scene_striking_nothing(scene):
    loop = ClosedLoop(load_scene(scene, SMALL), RunOptions(tracker="oracle", duration_s=SECONDS))
    assert loop.interval.strike is not None  # the check is on by default
    rec = loop.run()
    assert rec.error is None and rec.strike is None, rec.error
    assert "strike" not in rec.summary() and len(rec) == rec.n_planned
