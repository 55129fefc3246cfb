"""The committed studies still describe this code: one run of each is flown again and must equal its record.

A change that moves closed-loop numbers fails here, and the studies under
``docs/studies/`` must then be re-run from a fixed commit
(``docs/notes/stats.md``). The run flown again is a non-``mil`` one (OpenCV's
MIL cannot be seeded), ``srdcf`` first since it is the cheapest, on the
lowest seed and the first grid cell.

Bit-identity holds on one kind of machine: where this machine's
floating-point fingerprint differs from the one recorded with the study
(``platform.json``, :mod:`sim.experiments.machine`), the replay cannot be
expected to match, and the test says so as an expected failure.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

STUDIES = Path(__file__).resolve().parents[2] / "docs" / "studies"
PREFERRED = ("srdcf", "cpcf", "cpcf_paper", "nanotrack")  # cheapest first; mil is never replayed


def _studies() -> list[str]:
    return sorted(d.name for d in STUDIES.iterdir() if (d / "runs").is_dir() and any((d / "runs").glob("*.json")))


def _record_to_replay(study: str) -> dict:
    records = [json.loads(p.read_text()) for p in sorted((STUDIES / study / "runs").glob("*.json"))]
    ok = [r for r in records if r.get("outcome") == "completed" and r["tracker"] in PREFERRED]
    assert ok, f"{study}: no completed non-mil run to replay"
    return min(ok, key=lambda r: (PREFERRED.index(r["tracker"]), r["seed"], sorted(r["params"].items())))


def _canonical(summary: dict) -> str:
    return json.dumps(summary, sort_keys=True)  # NaN compares equal as text


def test_there_is_a_committed_study():
    assert "vibration" in _studies()


@pytest.mark.rendering
@pytest.mark.parametrize("study", _studies())
def test_a_committed_run_is_reproduced_by_this_code(study):
    from sim.experiments import machine
    from sim.experiments.sweep import RunSpec, execute

    recorded = machine.read(STUDIES / study)
    assert recorded is not None, f"docs/studies/{study}/{machine.FILE}: missing; the study's machine is unknown"
    here = machine.fingerprint()["numeric"]
    if here != recorded["numeric"]:
        differ = sorted(k for k in here if here[k] != recorded["numeric"].get(k))
        pytest.xfail(f"docs/studies/{study}: this machine computes floating point differently ({', '.join(differ)}) "
                     "from the one the study ran on, so its runs cannot be replayed bit for bit here")
    rec = _record_to_replay(study)
    spec = RunSpec(rec["base_scene"], tuple(sorted(rec["params"].items())), rec["tracker"], rec["seed"],
                   rec["duration_s"])
    assert spec.run_id == rec["run_id"]
    again = execute(spec, tracker_process=False)
    assert again["outcome"] == "completed", again.get("error")
    assert _canonical(again["summary"]) == _canonical(rec["summary"]), (
        f"docs/studies/{study}: run {rec['run_id']} ({rec['tracker']}, seed {rec['seed']}, {rec['params']}) no longer "
        "reproduces its committed record: this code moved the study's numbers, so re-run the study")
