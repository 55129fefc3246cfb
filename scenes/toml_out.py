"""Writing a config tree back as TOML: every field, defaults included, that the loader reads back to the same tree."""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import re

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _key(name: str) -> str:
    return name if _BARE_KEY.fullmatch(name) else _string(name)


def _string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters (DEL too) escaped."""
    out = []
    for ch in text:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _value(value, where: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where}: {value!r} has no TOML form the scene loader accepts")
        return repr(value)  # shortest text that reads back to the same double
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_value(v, f"{where}[{i}]") for i, v in enumerate(value)) + "]"
    raise ValueError(f"{where}: a {type(value).__name__} has no TOML form")


@functools.cache
def _field_comments(cls) -> dict[str, str]:
    """The trailing ``# ...`` comment of each field line in ``cls``'s source (units, meaning); {} without source."""
    try:
        source = inspect.getsource(cls)
    except (OSError, TypeError):
        return {}
    return {m.group(1): m.group(2).strip() for m in re.finditer(r"^\s+(\w+)\s*:[^#\n]*#\s?(.*)$", source, re.M)}


def _table(obj, path: tuple[str, ...], lines: list[str]) -> None:
    values = [(f.name, getattr(obj, f.name)) for f in dataclasses.fields(obj)]
    if path:
        doc = (type(obj).__doc__ or "").strip().splitlines()
        lines.append("")
        if doc:
            lines.append(f"# {doc[0]}")
        lines.append("[" + ".".join(_key(p) for p in path) + "]")
    comments = _field_comments(type(obj))
    for name, value in values:
        if not dataclasses.is_dataclass(value):
            line = f"{_key(name)} = {_value(value, '.'.join(path + (name,)))}"
            lines.append(f"{line}  # {comments[name]}" if comments.get(name) else line)
    for name, value in values:
        if dataclasses.is_dataclass(value):
            _table(value, path + (name,), lines)


def dumps(config, header: str = "") -> str:
    """``config`` (a dataclass tree such as :class:`scenes.config.SceneConfig`) as TOML text.

    Every field is written, defaults included: scalars and arrays as
    ``key = value`` lines (with the field's comment from the source, its
    unit), nested dataclasses as ``[a.b]`` tables (each headed by the first
    line of its class docstring as a comment). Floats are written
    with ``repr``, so they read back bit-identical.

    Parameters
    ----------
    config : dataclass instance
    header : str
        Comment lines put first (``#`` is added to each).

    Raises
    ------
    ValueError
        A field holds a value TOML cannot write (None, a non-finite float).
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    _table(config, (), lines)
    return "\n".join(lines) + "\n"
