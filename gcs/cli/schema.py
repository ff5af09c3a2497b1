"""``fwswarm schema``: the JSON Schema of a mission file (every section and key, its type, default and units).

Editors that speak the YAML language server (VS Code's YAML extension, Neovim's yamlls, JetBrains IDEs) complete
and check a mission file against it when the file's first line is ``# yaml-language-server:
$schema=./mission.schema.json`` (the path relative to the mission file); ``missions/mission.schema.json`` is this
command's output, kept in sync by a test. Printed to stdout, or written to ``--out FILE``. ``--check MISSION...``
instead loads every mission with the full loader (the checks an editor cannot make: those that need the built
structure) and prints one line per file, ``ok`` or the error. Exit status 0, or 2 if ``--out`` cannot be
written or a checked mission is invalid (one line each).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["schema_text", "add_parser", "run"]


def schema_text() -> str:
    """The mission JSON Schema as the text of ``missions/mission.schema.json`` (2-space indent, final newline)."""
    from gcs.mission.model import mission_json_schema

    return json.dumps(mission_json_schema(), indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def add_parser(subparsers: Any) -> None:
    """Register ``fwswarm schema``."""
    p = subparsers.add_parser("schema", help="print the JSON Schema of mission files (for editor completion)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", metavar="FILE", help="write the schema to FILE instead of stdout")
    p.add_argument("--check", nargs="+", metavar="MISSION", help="load these missions instead; one line each")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``fwswarm schema``: returns the exit status."""
    if args.check:
        return _check(args.check)
    text = schema_text()
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        Path(args.out).write_text(text, encoding="utf-8")
    except OSError as exc:
        sys.stderr.write(f"fwswarm schema: {args.out}: cannot write: {exc.strerror or exc}\n")
        return 2
    return 0


def _check(paths: list[str]) -> int:
    from gcs.mission.load import load_mission
    from gcs.mission.schema import MissionError

    status = 0
    for path in paths:
        try:
            load_mission(path)
        except MissionError as exc:
            sys.stdout.write(f"{exc}\n")
            status = 2
        else:
            sys.stdout.write(f"{path}: ok\n")
    return status
