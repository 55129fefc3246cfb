"""``--set KEY.PATH=VALUE`` arguments: dotted key paths with TOML literal values, for ``load_scene``."""

from __future__ import annotations

import re
import tomllib
from typing import Any

from .loader import SceneError

_KEY_PATH = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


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
    """Every ``--set`` argument, in order, as the leaf key paths they set.

    A table value sets each of its keys (``camera={height=240}`` is
    ``camera.height=240``): it merges into the scene's table instead of
    replacing it, so keys it does not name keep their values. A later
    argument wins over an earlier one that sets the same key or a key under
    it (``camera.width=480`` then ``camera={width=320}`` flies 320). The
    result is what the scene flies with, as recorded in ``summary.json``.
    An empty table (``camera={}``) is kept as is: it changes nothing in a
    table, and is refused where the key is not one.

    Raises
    ------
    SceneError
        A malformed argument (:func:`parse_assignment`), or a table key that
        is not a plain name (``camera={"a.b"=1}``).
    """
    out: dict[str, Any] = {}
    for item in items or []:
        key, value = parse_assignment(item)
        for path, leaf in _leaves(key, value, item):
            merges = isinstance(leaf, dict)  # an empty table: the keys under it stand
            for earlier in [k for k in out if k == path or (not merges and k.startswith(path + "."))]:
                del out[earlier]  # replaced by this later value
            out[path] = leaf
    return out


def _leaves(key: str, value: Any, item: str) -> list[tuple[str, Any]]:
    """(key path, value) of every non-table value under ``key`` (an empty table is a value), in order."""
    if not isinstance(value, dict) or not value:
        return [(key, value)]
    out = []
    for name, sub in value.items():
        if not _NAME.fullmatch(name):
            shown = item if item.isprintable() else repr(item)
            raise SceneError(f"--set {shown}: {key}: table key {name!r} is not a name (e.g. width)")
        out.extend(_leaves(f"{key}.{name}", sub, item))
    return out
