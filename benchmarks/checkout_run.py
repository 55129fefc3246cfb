"""One benchmark measurement in a fresh process that imports the project from a given checkout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path


def run_in_checkout(script: str, checkout: Path, scene: str, seconds: float) -> dict:
    """``script --worker SCENE --seconds S`` run with ``checkout`` first on the path; its last stdout line as JSON.

    Raises
    ------
    RuntimeError
        The worker failed; the message holds the end of its stderr.
    """
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    out = subprocess.run([sys.executable, script, "--worker", scene, "--seconds", str(seconds)], env=env,
                         cwd=checkout, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"measurement of {scene} in {checkout} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def add_checkout_arguments(parser, scenes: str, seconds: float) -> None:
    """The options of a benchmark that measures this checkout, optionally against ``--ref``, in fresh processes."""
    parser.add_argument("--ref", type=Path, help="another checkout to measure against (its code, this benchmark)")
    parser.add_argument("--scenes", default=scenes)
    parser.add_argument("--seconds", type=float, default=seconds, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs per scene and checkout")
    parser.add_argument("--worker", help="(internal: measure one scene in this process)")


def checkouts_of(ref: Path | None, marker: str, prog: str) -> dict[str, Path] | None:
    """{"this": this checkout} or {"ref": ref, "this": ...}; None (after one stderr line) if ``ref`` lacks ``marker``."""
    here = Path(__file__).resolve().parents[1]
    if ref is None:
        return {"this": here}
    if not (ref / marker).is_file():
        print(f"{prog}: --ref {ref} is not a uavtrack checkout with {marker}", file=sys.stderr)
        return None
    return {"ref": ref.resolve(), "this": here}


def alternating(checkouts: dict[str, Path], scenes: list[str], repeats: int):
    """(repeat, scene, checkout name) in the order that makes drift in the machine's load hit every checkout alike."""
    for rep in range(repeats):
        order = list(checkouts) if rep % 2 == 0 else list(reversed(checkouts))
        for scene in scenes:
            for name in order:
                yield rep, scene, name


class RunHasher:
    """A closed-loop observer that hashes what a run records: frame rows (less ``skip`` fields), images, events.

    ``feed`` adds anything else (the final state, commands); ``on_row``, if
    given, sees each row first (e.g. to collect a timing field).
    """

    def __init__(self, skip: frozenset[str], on_row=None) -> None:
        import hashlib

        self._digest = hashlib.sha256()
        self._skip, self._on_row = skip, on_row

    def feed(self, value) -> None:
        import numpy as np

        if isinstance(value, str):
            self._digest.update(value.encode())
        elif isinstance(value, np.ndarray):
            self._digest.update(value.tobytes())
        else:
            self._digest.update(repr(value).encode())

    def hexdigest(self) -> str:
        return self._digest.hexdigest()

    def on_frame(self, row, image, result) -> None:
        import dataclasses

        if self._on_row is not None:
            self._on_row(row)
        for f in dataclasses.fields(row):
            if f.name not in self._skip:
                self.feed(getattr(row, f.name))
        self.feed(image)

    def on_event(self, event) -> None:
        self.feed(json.dumps(event, sort_keys=True, default=str))

    def close(self, error) -> None:
        self.feed(str(error))

    def feed_final_state(self, loop, rec) -> None:
        """The world's final state and the run's jitter and error."""
        d = loop.world.data
        for value in (d.qpos, d.qvel, d.act):
            self.feed(value)
        self.feed(repr((rec.jitter_rms_deg, rec.jitter_hz, rec.error)))
