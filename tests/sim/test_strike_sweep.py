"""A strike in a sweep: the run is recorded crashed with its strike, and the report's crash table names the solid."""

import numpy as np
import pytest

from sim.experiments import stats
from sim.experiments.report import write_report
from sim.world.strike import Strike, StrikeCheck
from tests.sim.test_sweep import _sweep_file, _synthetic_records, _synthetic_sweep

_WHAT = "tree 7 canopy (at (1.0, 2.0), 6.0 m tall)"


@pytest.mark.rendering
def test_a_struck_run_is_recorded_crashed_with_its_strike(tmp_path, monkeypatch):
    from sim.experiments.sweep import execute, load_sweep

    real = StrikeCheck.check_flight

    def striking(self, world, t):
        if t > 12 / 30:  # after 12 frames
            return Strike(_WHAT, "canopy", t, np.array(world.data.qpos[0:3]), np.array(world.data.qpos[0:3]))
        return real(self, world, t)

    monkeypatch.setattr(StrikeCheck, "check_flight", striking)
    rec = execute(load_sweep(_sweep_file(tmp_path, duration=1.0)).runs()[0], tracker_process=False)
    assert rec["outcome"] == stats.CRASHED and not rec["ok"]
    assert rec["error"].startswith(f"VehicleStruck: struck {_WHAT} at t=0.408 s")
    s = rec["summary"]
    assert s["strike"]["what"] == _WHAT and s["strike"]["kind"] == "canopy"
    assert s["strike"]["t_s"] == pytest.approx(49 / 120)  # the first control step's end after 0.4 s
    assert s["frames"] == 13 < s["frames_planned"] == 30  # frame 12 was exposed before the strike ended its interval
    assert stats.survival_time(rec) == (pytest.approx(13 / 30), True)


def test_the_reports_crash_table_names_what_was_struck(tmp_path):
    sweep, recs = _synthetic_sweep(), _synthetic_records(effect=False)
    struck = next(r for r in recs if r["tracker"] == "good" and r.get("summary"))
    struck.update(ok=False, error=f"VehicleStruck: struck {_WHAT} at t=2.500 s, vehicle at (1.00, 2.00, 5.00) m")
    struck["summary"].update(frames=75, frames_planned=300, strike={"what": _WHAT, "kind": "canopy", "t_s": 2.5,
                                                                    "position_m": [1.0, 2.0, 5.0],
                                                                    "point_m": [1.2, 2.0, 5.0]})
    struck["summary"]["tracking"]["scored_frames"] = 75
    report = write_report(sweep, recs, tmp_path).read_text()
    assert "1 crashed (counted as failures)" in report
    assert "| struck | error |" in report
    assert f"| 75/300 | {_WHAT} (canopy) at 2.50 s | VehicleStruck: struck {_WHAT}" in report
