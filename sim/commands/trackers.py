"""``uavtrack trackers``: every tracker this installation can name, where it comes from, and whether it builds here."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from tracker import registry
from tracker.specs import ENTRY_POINT_GROUP, ORACLE, classify, entry_points

NAME = "trackers"


def register(subparsers) -> None:
    subparsers.add_parser(NAME, help="list built-in and installed trackers and whether they build here")


def run(args: argparse.Namespace) -> int:
    print_trackers(list_trackers())
    return 0


@dataclass(frozen=True, kw_only=True)
class TrackerListing:
    """One line of the listing."""

    name: str  # the spec that names it
    source: str  # "built-in", "optional" (a built-in adapter for another OpenCV build), "internal", "entry point"
    buildable: bool
    note: str  # what it is, or why it cannot be built


def list_trackers(build_plugins: bool = True) -> list[TrackerListing]:
    """The built-in trackers, the oracle and every installed ``uavtrack.trackers`` entry point.

    Parameters
    ----------
    build_plugins : bool
        Call each plugin's factory to prove it builds (a plugin cannot say
        otherwise whether its assets are there), each in a spawned process of
        its own (:func:`sim.loop.tracker_process.probe_tracker`): a plugin
        that raises, calls ``sys.exit`` or ``os._exit``, or hangs is listed
        as not building, with why, and the others are still listed. Without
        it the plugins are only imported, in the same way. Built-ins are
        judged without building them (:func:`tracker.registry.unavailable_reason`).
    """
    from sim.loop.tracker_process import probe_tracker

    rows = []
    for name in registry.TRACKER_NAMES:
        reason = registry.unavailable_reason(name)
        rows.append(TrackerListing(name=name, source="optional" if name in registry.OPTIONAL else "built-in",
                                   buildable=reason is None,
                                   note=reason or registry.DESCRIPTIONS.get(name, "")))
    rows.append(TrackerListing(name=ORACLE, source="internal", buildable=True,
                               note="the projected ground-truth box (closed loop only: run, export, sweeps)"))
    for name, eps in sorted(entry_points().items()):
        origins = "; ".join(f"{ep.dist.name} {ep.dist.version}: {ep.value}" if ep.dist else ep.value for ep in eps)
        if name in registry.TRACKER_NAMES or name == ORACLE:
            rows.append(TrackerListing(name=name, source="entry point", buildable=False,
                                       note=f"{origins}; shadowed by the built-in of that name (name it as "
                                            f"{eps[0].value} instead)"))
            continue
        try:
            origin = classify(name).origin
            probe_tracker(name, build=build_plugins)
            rows.append(TrackerListing(name=name, source="entry point", buildable=True, note=origin))
        except Exception as exc:  # noqa: BLE001 - whatever the plugin did, it is one line of the listing
            reason = " ".join(str(exc).split()).removeprefix(f"tracker {name!r}: ")
            rows.append(TrackerListing(name=name, source="entry point", buildable=False,
                                       note=reason or type(exc).__name__))
    return rows


def print_trackers(rows: list[TrackerListing]) -> None:
    width = max(len(r.name) for r in rows)
    print(f"{'name':<{width}}  {'source':<11}  {'builds':<6}  what / why not")
    for r in rows:
        print(f"{r.name:<{width}}  {r.source:<11}  {'yes' if r.buildable else 'no':<6}  {r.note}")
    if not any(r.source == "entry point" for r in rows):
        print(f"(no package registers trackers under the {ENTRY_POINT_GROUP} entry points)")
    print("Any package.module:attr naming a zero-argument callable that returns a tracker works too (source: module); "
          "uavtrack check-tracker SPEC tries one.")
