"""``uavtrack scenes show NAME [--set ...]``: a scene fully resolved, as TOML that loads back to the same config."""

from __future__ import annotations

from typing import Any

from scenes.loader import load_scene, resolve_scene_path
from scenes.toml_out import dumps


def show_scene(name_or_path: str, overrides: dict[str, Any]) -> str:
    """The TOML text of scene ``name_or_path`` with ``overrides`` applied, every default written out.

    Raises
    ------
    SceneError
        Unknown scene, or an override the loader refuses (naming the key).
    """
    cfg = load_scene(name_or_path, overrides)
    sets = ", ".join(f"{k}={v!r}" for k, v in overrides.items())
    header = (f"{cfg.name}: {resolve_scene_path(name_or_path)}, fully resolved (every default written out)"
              + (f"\nwith --set {sets}" if sets else "")
              + "\nSave it as a .toml file to start a new scene from it; it loads back to the same config.")
    return dumps(cfg, header=header)
