"""Naming a tracker: built-in names, entry points and module:attr specs, and one-line refusals of everything else."""

from __future__ import annotations

import pytest

from tracker import Tracker, TrackerSpecError, build_tracker, resolve_tracker
from tracker.appearance import AppearanceConfidence
from tracker.opencv_peers import OpenCVTracker
from tracker.params import CPCFParams

from .plugin_dist import write_dist_info
from .plugin_trackers import Follower

PLUGINS = "tests.tracker.plugin_trackers"


def test_a_builtin_name_resolves_to_the_registry_and_builds():
    source = resolve_tracker("mil")
    assert (source.kind, source.origin, source.slug) == ("built-in", "tracker.registry", "mil")
    tracker = build_tracker("mil")
    assert isinstance(tracker, AppearanceConfidence) and isinstance(tracker, Tracker)  # MIL behind its appearance check
    assert isinstance(tracker.inner, OpenCVTracker)


def test_a_module_spec_builds_the_callable_it_names():
    source = resolve_tracker(f"{PLUGINS}:Follower")
    assert source.kind == "module" and source.slug == "tests.tracker.plugin_trackers_Follower"
    assert type(build_tracker(source)) is Follower
    with pytest.raises(TrackerSpecError, match="takes no CPCFParams"):
        build_tracker(source, params=CPCFParams())


@pytest.mark.parametrize("spec,reason", [
    ("no_such_tracker", "unknown tracker: not a built-in (cpcf, "),
    ("bad spec:x", "not of the form package.module:attr"),
    ("tests.tracker.no_such_module:X", "importing tests.tracker.no_such_module failed: ModuleNotFoundError: "
                                       "No module named 'tests.tracker.no_such_module'"),
    ("tests.tracker.plugin_broken:Anything", "importing tests.tracker.plugin_broken failed: ModuleNotFoundError: "
                                             "No module named 'uavtrack_tests_no_such_dependency'"),
    (f"{PLUGINS}:Missing", f"module {PLUGINS} has no attribute 'Missing'"),
    (f"{PLUGINS}:Follower.nope", f"{PLUGINS}.Follower has no attribute 'nope'"),
    (f"{PLUGINS}:NOT_CALLABLE", "is int 42, not a zero-argument callable that returns a tracker"),
    (f"{PLUGINS}:NoUpdate", "returned an object of type NoUpdate without update"),
    (f"{PLUGINS}:failing_factory", "building it raised RuntimeError: weights missing: run fetch-weights first"),
    ("oracle", "the ground-truth oracle exists only inside the closed loop"),
])
def test_every_unusable_spec_is_one_line_naming_it_and_the_reason(spec, reason):
    with pytest.raises(TrackerSpecError) as exc:
        build_tracker(spec)
    message = str(exc.value)
    assert message.startswith(f"tracker {spec!r}: ") and reason in message and "\n" not in message, message


def test_the_oracle_resolves_only_where_the_closed_loop_asks_for_it():
    assert resolve_tracker("oracle", allow_oracle=True).kind == "oracle"
    with pytest.raises(TrackerSpecError, match="not a tracker object"):
        build_tracker(resolve_tracker("oracle", allow_oracle=True))


def test_entry_points_register_trackers_and_cannot_shadow_builtins(tmp_path, monkeypatch):
    root = write_dist_info(tmp_path / "a", "uavtrack-test-plugin", "1.2", {
        "follower": f"{PLUGINS}:Follower", "cpcf": f"{PLUGINS}:Follower", "broken": "tests.tracker.plugin_broken:X"})
    monkeypatch.syspath_prepend(str(root))
    source = resolve_tracker("follower")
    assert (source.kind, source.origin) == ("entry point", f"uavtrack-test-plugin 1.2: {PLUGINS}:Follower")
    assert type(build_tracker("follower")) is Follower
    assert resolve_tracker("cpcf").kind == "built-in"  # a plugin cannot take over a built-in's name
    with pytest.raises(TrackerSpecError) as exc:
        resolve_tracker("broken")
    assert str(exc.value).startswith("tracker 'broken': entry point uavtrack-test-plugin 1.2: "
                                     "tests.tracker.plugin_broken:X failed to load: ModuleNotFoundError")
    with pytest.raises(TrackerSpecError, match=r"under the uavtrack.trackers entry points \(broken, follower\)"):
        resolve_tracker("folower")


def test_a_name_two_packages_register_is_refused_naming_both(tmp_path, monkeypatch):
    for sub, dist in (("a", "plugin-a"), ("b", "plugin-b")):
        monkeypatch.syspath_prepend(str(write_dist_info(tmp_path / sub, dist, "1.0", {"same": f"{PLUGINS}:Follower"})))
    with pytest.raises(TrackerSpecError, match=r"registered by 2 packages .*plugin-a 1.0.*; name it as module:attr"):
        resolve_tracker("same")
