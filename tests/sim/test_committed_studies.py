"""The committed studies still describe this code: runs of each are flown again and must equal their records.

A change that moves closed-loop numbers fails here, and the studies under
``docs/studies/`` must then be re-run from a fixed commit
(``docs/notes/stats.md``). Two cells of each study are flown again: the
lowest (the studied stress off) and the hardest (the highest value of the
study's swept key, where the stress is strongest). In each the run flown is
a completed non-``mil`` one (OpenCV's MIL cannot be seeded), ``srdcf`` first
since it is the cheapest, on the lowest seed.

Bit-identity holds on one kind of machine: the study's ``platform.json``
(:mod:`sim.experiments.machine`) names the floating-point fingerprint of the
machine it ran on. Where this machine's differs, the replay cannot be
expected to match and nothing is flown: under CI (``CI=true``) the test
fails, naming both fingerprints (a CI that cannot check the studies must not
look green); elsewhere it is skipped with that reason. Re-running a study on
this kind of machine writes its fingerprint, and the replay then runs here.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim.experiments import machine

from .conftest import _under_ci  # CI=true: the same test as the GL policy's

STUDIES = Path(__file__).resolve().parents[2] / "docs" / "studies"
PREFERRED = ("srdcf", "cpcf", "cpcf_paper", "nanotrack")  # cheapest first; mil is never replayed
CELLS = ("lowest", "hardest")


def _studies() -> list[str]:
    return sorted(d.name for d in STUDIES.iterdir() if (d / "runs").is_dir() and any((d / "runs").glob("*.json")))


def _swept_key(study: str) -> str:
    """The one parameter the study varies (of its summary's ``sweep.swept``, those with more than one value).

    A grid key with a single value (``onboard.timing = ["compute"]``) fixes a setting for the whole study and
    has no levels, so it does not define the hardest cell.
    """
    swept = json.loads((STUDIES / study / "summary.json").read_text())["sweep"]["swept"]
    records = [json.loads(p.read_text()) for p in sorted((STUDIES / study / "runs").glob("*.json"))]
    varied = [k for k in swept if len({json.dumps(r["params"].get(k)) for r in records}) > 1]
    assert len(varied) == 1, f"{study}: varies {varied} (of {swept}); its hardest cell is not defined by one key"
    return varied[0]


def _record_to_replay(study: str, cell: str) -> dict:
    """The run of ``cell`` ("lowest" or "hardest") flown again: the cheapest tracker's lowest completed seed."""
    key = _swept_key(study)
    records = [json.loads(p.read_text()) for p in sorted((STUDIES / study / "runs").glob("*.json"))]
    value = (min if cell == "lowest" else max)(r["params"][key] for r in records)
    ok = [r for r in records if r["params"][key] == value and r.get("outcome") == "completed"
          and r["tracker"] in PREFERRED]
    assert ok, f"{study}: no completed non-mil run at {key} = {value} to replay"
    return min(ok, key=lambda r: (PREFERRED.index(r["tracker"]), r["seed"], sorted(r["params"].items())))


def _canonical(summary: dict) -> str:
    return json.dumps(summary, sort_keys=True)  # NaN compares equal as text


def _describe(fp: dict) -> str:
    m = fp.get("machine") or {}
    libs = ", ".join(f"{k} {m[k]}" for k in ("python", "numpy", "opencv", "numba", "mujoco") if m.get(k))
    return f"{json.dumps(fp['numeric'], sort_keys=True)} ({m.get('arch')}, {m.get('cpu')}; {libs})"


def _check_machine(study: str) -> None:
    """Return when this machine computes as the study's did; else fail under CI, skip elsewhere, naming both."""
    recorded = machine.read(STUDIES / study)
    assert recorded is not None, f"docs/studies/{study}/{machine.FILE}: missing; the study's machine is unknown"
    here = machine.fingerprint()
    if here["numeric"] == recorded["numeric"]:
        return
    differ = sorted(k for k in set(here["numeric"]) | set(recorded["numeric"])
                    if here["numeric"].get(k) != recorded["numeric"].get(k))
    reason = (f"docs/studies/{study}: this machine computes floating point differently ({', '.join(differ)}) from "
              f"the one the study ran on, so its runs cannot be replayed bit for bit here. This machine: "
              f"{_describe(here)}; the study's {machine.FILE}: {_describe(recorded)}. Re-run the study on this kind "
              "of machine, or check it on the study's")
    if _under_ci():
        pytest.fail(reason, pytrace=False)
    pytest.skip(reason)


def test_there_is_a_committed_study():
    assert "vibration" in _studies()


def test_the_two_cells_replayed_are_the_lowest_and_the_hardest():
    for study in _studies():
        key = _swept_key(study)
        values = {json.loads(p.read_text())["params"][key] for p in (STUDIES / study / "runs").glob("*.json")}
        low, high = (_record_to_replay(study, cell) for cell in CELLS)
        assert low["params"][key] == min(values) < high["params"][key] == max(values), study
        for rec in (low, high):
            assert rec["outcome"] == "completed" and rec["tracker"] != "mil", (study, rec["run_id"])


def test_a_machine_that_computes_differently_fails_under_ci_naming_both_fingerprints(monkeypatch):
    study = _studies()[0]
    recorded = machine.read(STUDIES / study)
    other = {"numeric": {**recorded["numeric"], "numpy": "0123456789abcdef"}, "machine": {"arch": "elsewhere"}}
    monkeypatch.setattr(machine, "fingerprint", lambda: other)
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception) as failed:
        _check_machine(study)
    text = str(failed.value)
    assert "(numpy)" in text and "0123456789abcdef" in text and recorded["numeric"]["numpy"] in text
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception, match="0123456789abcdef"):  # outside CI: skipped, with the reason
        _check_machine(study)
    monkeypatch.setenv("CI", "true")
    monkeypatch.setattr(machine, "fingerprint", lambda: recorded)
    assert _check_machine(study) is None  # the study's own kind of machine: the replay runs, under CI or not


@pytest.mark.rendering
@pytest.mark.parametrize("cell", CELLS)
@pytest.mark.parametrize("study", _studies())
def test_a_committed_run_is_reproduced_by_this_code(study, cell):
    from sim.experiments.onboard_costs import read_costs
    from sim.experiments.sweep import RunSpec, execute

    _check_machine(study)  # before anything is flown
    rec = _record_to_replay(study, cell)
    spec = RunSpec(rec["base_scene"], tuple(sorted(rec["params"].items())), rec["tracker"], rec["seed"],
                   rec["duration_s"])
    assert spec.run_id == rec["run_id"]
    costs = read_costs(STUDIES / study)  # a study in onboard compute timing flies every run on its calibrated costs
    again = execute(spec, tracker_process=False, **({"onboard_costs": costs["cost_ms"]} if costs else {}))
    assert again["outcome"] == "completed", again.get("error")
    assert _canonical(again["summary"]) == _canonical(rec["summary"]), (
        f"docs/studies/{study}: run {rec['run_id']} ({cell} cell: {rec['tracker']}, seed {rec['seed']}, "
        f"{rec['params']}) no longer reproduces its committed record: this code moved the study's numbers, so "
        f"re-run the study{_version_note(study)}")


def _version_note(study: str) -> str:
    """The libraries whose versions differ from the study's (not in the fingerprint, yet they can move numbers)."""
    here, there = machine.fingerprint().get("machine") or {}, (machine.read(STUDIES / study) or {}).get("machine") or {}
    moved = [f"{k} {there.get(k)} -> {here.get(k)}" for k in sorted(set(here) | set(there))
             if k not in ("arch", "cpu") and here.get(k) != there.get(k)]
    return f" (library versions differ from the study's: {', '.join(moved)})" if moved else ""
