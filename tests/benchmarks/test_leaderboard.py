"""The leaderboard's per-attribute table: where the matched simulation ranks trackers as the real clips do."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "leaderboard.py"


@pytest.fixture(scope="module")
def leaderboard():
    spec = importlib.util.spec_from_file_location("leaderboard", _PATH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _scores(table: dict[str, list[float]], names: list[str]) -> dict:
    return {t: {s: {"auc": a, "precision": a} for s, a in zip(names, aucs)} for t, aucs in table.items()}


def test_ranks_are_by_mean_auc_best_first(leaderboard):
    assert leaderboard.ranks({"a": 0.2, "b": 0.7, "c": 0.5}) == {"b": 1, "c": 2, "a": 3}


def test_an_attribute_whose_scenes_reverse_the_real_order_has_tau_minus_one_and_names_the_moves(leaderboard):
    trackers = ["t1", "t2", "t3", "t4"]
    real = _scores({"t1": [0.8, 0.8], "t2": [0.6, 0.6], "t3": [0.4, 0.4], "t4": [0.2, 0.2]}, ["r1", "r2"])
    # "low resolution" scenes reverse the order; "camera motion" ones keep it
    sim = _scores({"t1": [0.1, 0.9], "t2": [0.2, 0.7], "t3": [0.3, 0.5], "t4": [0.4, 0.3]}, ["s_lr", "s_cm"])
    rows = leaderboard.attribute_rows(real, sim, trackers, {"s_lr": ("low resolution",), "s_cm": ("camera motion",),
                                                            "s_absent": ("full occlusion",)})
    by = {r["attribute"]: r for r in rows}
    assert set(by) == {"low resolution", "camera motion"}  # an attribute no exported scene has is left out
    assert by["low resolution"]["tau"] == pytest.approx(-1.0) and by["camera motion"]["tau"] == pytest.approx(1.0)
    assert by["low resolution"]["flips"] == [("t1", 1, 4), ("t4", 4, 1)] and by["camera motion"]["flips"] == []
    assert by["low resolution"]["sequences"] == ["s_lr"]


def test_a_tie_gives_no_tau_and_a_sequence_some_tracker_lacks_is_left_out(leaderboard):
    trackers = ["t1", "t2"]
    real = _scores({"t1": [0.8], "t2": [0.6]}, ["r1"])
    sim = _scores({"t1": [0.0, 0.5], "t2": [0.0, 0.4]}, ["s_tie", "s_half"])
    del sim["t2"]["s_half"]  # t2 was not scored there
    rows = leaderboard.attribute_rows(real, sim, trackers, {"s_tie": ("low resolution",), "s_half": ("camera motion",)})
    assert [(r["attribute"], r["tau"]) for r in rows] == [("low resolution", None)]
