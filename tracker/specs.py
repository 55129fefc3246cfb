"""Naming a tracker: one resolver for the CLI, sweep files, the tracker process, workers and benchmarks.

A tracker spec is a string, in one of three forms, tried in this order:

1. a built-in name (``cpcf``, ``srdcf``, ``nanotrack``, ``mil``, ...; see
   :data:`tracker.registry.TRACKER_NAMES`);
2. a name an installed package registers under the entry-point group
   ``uavtrack.trackers``; the entry point's value is a zero-argument callable
   (a class, a function) that returns a tracker::

       [project.entry-points."uavtrack.trackers"]
       ncc = "uavtrack_ncc:NCCTracker"

3. ``package.module:attr`` (``attr`` may be dotted), the same kind of
   callable, importable here.

The string is what travels: a spawned tracker process, a pool worker or a
Ray task builds its tracker from the same spec, so every form works wherever
a built-in does (the module or the package must be importable there too).

Every way a spec can fail (an unknown name, a module that fails to import, a
missing attribute, a callable that raises or returns something without
``initialize``/``update``) raises :class:`TrackerSpecError` with one line that
names the spec and the reason.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from typing import Literal

from . import registry
from .errors import TrackerError, TrackerUnavailableError
from .protocol import missing_methods

ENTRY_POINT_GROUP = "uavtrack.trackers"
ORACLE = "oracle"  # the closed loop's ground-truth path (sim.loop.oracle); not a tracker object
_DOTTED = r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*"
_MODULE_SPEC = re.compile(rf"({_DOTTED}):({_DOTTED})")

SourceKind = Literal["built-in", "entry point", "module", "oracle"]


class TrackerSpecError(TrackerUnavailableError):
    """A tracker spec names nothing buildable; the message names the spec and the reason."""


@dataclass(frozen=True, kw_only=True)
class TrackerSource:
    """Where a tracker spec leads.

    Attributes
    ----------
    spec : str
        The spec as given.
    kind : {"built-in", "entry point", "module", "oracle"}
    origin : str
        Where it comes from: the registry, ``<dist> <version>: <module:attr>``
        for an entry point, ``module:attr`` for a module spec.
    description : str
        One line for listings (built-ins only).
    factory : callable, optional
        The zero-argument callable of an entry point or module spec (None for
        built-ins, which :func:`build` makes with their parameters).
    """

    spec: str
    kind: SourceKind
    origin: str
    description: str = ""
    factory: Callable[[], object] | None = field(default=None, compare=False, repr=False)

    @property
    def slug(self) -> str:
        """The spec as one harmless path component (for output folders)."""
        return re.sub(r"[^A-Za-z0-9_.-]+", "_", self.spec).strip("._-") or "tracker"


def _fail(spec: str, reason: str) -> TrackerSpecError:
    return TrackerSpecError(f"tracker {spec!r}: {reason}")


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text and text[0] else type(exc).__name__


def _callable_or_fail(spec: str, obj, where: str) -> Callable[[], object]:
    if not callable(obj):
        raise _fail(spec, f"{where} is {type(obj).__name__} {obj!r:.40}, not a zero-argument callable that returns "
                          "a tracker")
    return obj


def entry_points() -> dict[str, list[metadata.EntryPoint]]:
    """The installed ``uavtrack.trackers`` entry points by name (a name two packages register lists both)."""
    found: dict[str, list[metadata.EntryPoint]] = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, [])
        if not any(e.value == ep.value and _dist_of(e) == _dist_of(ep) for e in found[ep.name]):
            found[ep.name].append(ep)  # the same distribution seen twice on sys.path counts once
    return found


def _dist_of(ep: metadata.EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    return f"{dist.name} {dist.version}" if dist is not None else "unknown package"


def _from_entry_point(spec: str, eps: list[metadata.EntryPoint]) -> TrackerSource:
    if len(eps) > 1:
        raise _fail(spec, f"registered by {len(eps)} packages under {ENTRY_POINT_GROUP} "
                          f"({'; '.join(f'{_dist_of(e)}: {e.value}' for e in eps)}); name it as module:attr instead")
    ep = eps[0]
    origin = f"{_dist_of(ep)}: {ep.value}"
    try:
        obj = ep.load()
    except Exception as exc:  # noqa: BLE001 - a plugin's import error becomes one line
        raise _fail(spec, f"entry point {origin} failed to load: {_describe(exc)}") from exc
    return TrackerSource(spec=spec, kind="entry point", origin=origin,
                         factory=_callable_or_fail(spec, obj, f"entry point {origin}"))


def _from_module(spec: str, module_name: str, attr: str) -> TrackerSource:
    try:
        obj = importlib.import_module(module_name)
    except Exception as exc:  # noqa: BLE001 - ImportError, or whatever the module raises on import
        raise _fail(spec, f"importing {module_name} failed: {_describe(exc)}") from exc
    for i, part in enumerate(attr.split(".")):
        if not hasattr(obj, part):
            owner = ".".join([module_name] + attr.split(".")[:i]) if i else f"module {module_name}"
            raise _fail(spec, f"{owner} has no attribute {part!r}")
        obj = getattr(obj, part)
    return TrackerSource(spec=spec, kind="module", origin=spec, factory=_callable_or_fail(spec, obj, spec))


ISOLATED_KINDS = ("entry point", "module")  # a user's code: it runs in a process of its own (sim.loop.tracker_process)


def is_isolated(source: TrackerSource) -> bool:
    """Whether ``source`` is a user's tracker (an entry point or a module spec), which never runs in the loop's process."""
    return source.kind in ISOLATED_KINDS


def classify(spec: str, *, allow_oracle: bool = False) -> TrackerSource:
    """What kind of tracker ``spec`` names, without importing or running any of a plugin's code.

    A user's tracker (:data:`ISOLATED_KINDS`) must not run code in the process
    that holds the ground truth, not even at import, so the loop, the sweep
    and the benchmark name it with this and leave :func:`resolve` and
    :func:`build` to the tracker's own process. An entry point is looked up
    in the installed packages' metadata only (not loaded); a module spec is
    checked for its form only. The returned source has no ``factory``.

    Raises
    ------
    TrackerSpecError
        What :func:`resolve` raises for a spec that names nothing (an unknown
        name, a malformed module spec, an entry point two packages register);
        an import or build failure shows only where the tracker is built.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise TrackerSpecError(f"tracker spec must be a non-empty string, got {spec!r}")
    if spec == ORACLE or spec in registry.TRACKER_NAMES:
        return resolve(spec, allow_oracle=allow_oracle)  # imports nothing of a user's
    if ":" in spec:
        if _MODULE_SPEC.fullmatch(spec) is None:
            raise _fail(spec, "not of the form package.module:attr (e.g. my_trackers.ncc:make_tracker)")
        return TrackerSource(spec=spec, kind="module", origin=spec)
    eps = entry_points().get(spec)
    if eps:
        if len(eps) > 1:
            raise _fail(spec, f"registered by {len(eps)} packages under {ENTRY_POINT_GROUP} "
                              f"({'; '.join(f'{_dist_of(e)}: {e.value}' for e in eps)}); name it as module:attr "
                              "instead")
        return TrackerSource(spec=spec, kind="entry point", origin=f"{_dist_of(eps[0])}: {eps[0].value}")
    return resolve(spec)  # raises the unknown-tracker line


def resolve(spec: str, *, allow_oracle: bool = False) -> TrackerSource:
    """Find what ``spec`` names, importing a plugin's module but building nothing.

    Parameters
    ----------
    spec : str
        Built-in name, entry-point name or ``package.module:attr``.
    allow_oracle : bool
        Accept ``"oracle"``, the closed loop's ground-truth path (``run``,
        ``export`` and sweeps); the offline benchmark and tracker processes
        do not take it.

    Raises
    ------
    TrackerSpecError
        One line naming ``spec`` and why it names nothing buildable.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise TrackerSpecError(f"tracker spec must be a non-empty string, got {spec!r}")
    if spec == ORACLE:
        if not allow_oracle:
            raise _fail(spec, "the ground-truth oracle exists only inside the closed loop (run, export, sweeps); "
                              "it is not a tracker object")
        return TrackerSource(spec=spec, kind="oracle", origin="sim.loop.oracle",
                             description="the projected ground-truth box (an upper bound; closed loop only)")
    if spec in registry.TRACKER_NAMES:
        return TrackerSource(spec=spec, kind="built-in", origin="tracker.registry",
                             description=registry.DESCRIPTIONS.get(spec, ""))
    if ":" in spec:
        match = _MODULE_SPEC.fullmatch(spec)
        if match is None:
            raise _fail(spec, "not of the form package.module:attr (e.g. my_trackers.ncc:make_tracker)")
        return _from_module(spec, match.group(1), match.group(2))
    eps = entry_points().get(spec)
    if eps:
        return _from_entry_point(spec, eps)
    plugins = sorted(n for n in entry_points() if n not in registry.TRACKER_NAMES and n != ORACLE)
    raise _fail(spec, f"unknown tracker: not a built-in ({', '.join(registry.TRACKER_NAMES)}), not registered "
                      f"under the {ENTRY_POINT_GROUP} entry points ({', '.join(plugins) or 'none installed'}), "
                      "and not package.module:attr")


def build(spec: str | TrackerSource, *, params=None, cn_table="auto"):
    """Build the tracker ``spec`` names.

    Parameters
    ----------
    spec : str or TrackerSource
    params : CPCFParams, optional
        Parameters of a CPCF-family built-in; refused for any other tracker.
    cn_table : ndarray, path, "auto" or None
        Color Names table of CPCF-family built-ins; other trackers ignore it.

    Returns
    -------
    Tracker
        An object with ``initialize`` and ``update`` (:class:`tracker.protocol.Tracker`).

    Raises
    ------
    TrackerSpecError
        What :func:`resolve` raises; a plugin callable that raised, or that
        returned an object without ``initialize``/``update``; ``params`` for a
        tracker that is not CPCF-family.
    TrackerError
        What building a built-in raises (a missing OpenCV contrib build,
        absent NanoTrack weights), as :func:`tracker.registry.create_tracker`.
    """
    source = spec if isinstance(spec, TrackerSource) else resolve(spec)
    if source.factory is None and is_isolated(source):  # named by classify(): import it now
        source = resolve(source.spec)
    if source.kind == "oracle":
        resolve(source.spec)  # raises the oracle's refusal
    if source.kind == "built-in":
        return registry.create_tracker(source.spec, params=params, cn_table=cn_table)
    if params is not None:
        raise _fail(source.spec, "takes no CPCFParams (only CPCF-family built-ins do)")
    try:
        tracker = source.factory()
    except TrackerError as exc:  # the plugin's own typed error: keep its message, add the spec
        raise _fail(source.spec, f"building it failed: {exc}") from exc
    except Exception as exc:  # noqa: BLE001 - whatever a plugin raises becomes one line
        raise _fail(source.spec, f"building it raised {_describe(exc)}") from exc
    missing = missing_methods(tracker)
    if missing:
        raise _fail(source.spec, f"{source.origin} returned an object of type {type(tracker).__name__} without "
                                 f"{' and '.join(missing)} (a tracker needs initialize(frame, box) and update(frame))")
    return tracker
