"""``uavtrack scenes``: list the shipped scenes; ``scenes show NAME [--set ...]``: one scene fully resolved, as TOML
that loads back to the same config."""

from __future__ import annotations

import argparse
from typing import Any

from scenes.loader import SceneError, list_scene_names, load_scene, resolve_scene_path
from scenes.overrides import parse_assignments
from scenes.toml_out import dumps
from sim.commands.arguments import add_set_option

NAME = "scenes"
LOADS_SCENES = True


def register(subparsers) -> None:
    scenes = subparsers.add_parser(NAME, help="list the shipped scenes (scenes show NAME: one scene as TOML)")
    scenes_sub = scenes.add_subparsers(dest="scenes_command")
    show = scenes_sub.add_parser("show", help="print a scene fully resolved as TOML, every default included")
    show.add_argument("scene", help="scene name or path to a .toml file")
    add_set_option(show)


def run(args: argparse.Namespace) -> int:
    if args.scenes_command == "show":
        print(show_scene(args.scene, parse_assignments(args.set)), end="")
        return 0
    for name in list_scene_names():
        try:
            cfg = load_scene(name)
            print(f"{name:18s} {cfg.target.kind:7s} {cfg.duration_s:5.0f} s  {cfg.description}")
        except SceneError as exc:
            print(f"{name:18s} INVALID: {exc}")
    return 0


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
