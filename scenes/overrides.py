"""``--set KEY.PATH=VALUE`` arguments: dotted key paths with TOML literal values, for ``load_scene``."""

from __future__ import annotations

import re
import tomllib
from typing import Any

from .loader import SceneError

_KEY_PATH = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*")


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"camera.width=320"`` -> ``("camera.width", 320)``.

    The value is a TOML literal: ``320``, ``2.5``, ``true``, ``"orbit"``
    (strings need their quotes), ``[-14.0, -21.75, 20.0]``.
    Whether the key exists and the value fits is the loader's to say.

    Raises
    ------
    SceneError
        No ``=``, a key that is not a dotted path of names, or a value that is
        not one TOML literal; the message names the argument.
    """
    shown = text if text.isprintable() else repr(text)
    key, sep, literal = text.partition("=")
    key, literal = key.strip(), literal.strip()
    if not sep:
        raise SceneError(f"--set {shown}: expected KEY.PATH=VALUE (e.g. camera.width=320)")
    if not _KEY_PATH.fullmatch(key):
        raise SceneError(f"--set {shown}: {key!r} is not a dotted key path (e.g. flight.chase.mode)")
    try:
        parsed = tomllib.loads(f"value = {literal}")
    except tomllib.TOMLDecodeError:
        hint = f" (a string needs quotes: {key}='\"{literal}\"')" if re.fullmatch(r"[A-Za-z_][\w.-]*", literal) else ""
        raise SceneError(f"--set {shown}: {key}: {literal!r} is not a TOML value{hint}") from None
    if set(parsed) != {"value"}:
        raise SceneError(f"--set {shown}: {key}: {literal!r} is not a single TOML value")
    return key, parsed["value"]


def parse_assignments(items: list[str] | None) -> dict[str, Any]:
    """Every ``--set`` argument, in order (a key given twice keeps its last value)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, value = parse_assignment(item)
        out.pop(key, None)
        out[key] = value
    return out
