"""Checking and creating an output folder, with a one-line reason when it cannot be used. Nothing heavy is
imported here (``fwswarm run`` checks its ``--out`` before it starts the simulator)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["folder_contents", "check_output_dir", "prepare_output_dir"]


def folder_contents(path: str | Path, limit: int = 3) -> list[str]:
    """Up to ``limit`` names (sorted) of what ``path`` holds, hidden names (``.*``) left out; [] when it is not a
    folder or holds nothing visible."""
    try:
        names = sorted(e.name for e in os.scandir(path) if not e.name.startswith("."))
    except OSError:
        return []
    return names[:limit] + ([f"... {len(names) - limit} more"] if len(names) > limit else [])


def check_output_dir(path: str | Path, option: str = "--out", force: bool = True) -> str | None:
    """Why ``path`` cannot be an output folder, as one line naming ``option`` (None if it can).

    It can when it is an existing writable folder, or when its nearest existing ancestor is a
    writable folder (the missing folders are created when the outputs are written). Writability is
    tested by creating an unnamed temporary file there; nothing is created. Without ``force`` a folder
    that already holds something (a run's files, or anything else but hidden files) is refused too: a run
    never overwrites another unless asked to (``--force``).
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        return f"{option} {p}: exists and is not a folder"
    held = folder_contents(p) if not force and p.is_dir() else []
    if held:
        return (f"{option} {p}: already holds files ({', '.join(held)}); a run does not overwrite them: add --force "
                f"to write this run over them, or leave out {option} for a new folder")
    probe = p
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        return f"{option} {p}: {probe} is not a folder"
    try:  # a real probe (permissions, read-only file systems, /proc, root): an unnamed file (O_TMPFILE)
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        return f"{option} {p}: cannot write in {probe}: {exc.strerror or exc}"
    return None


def prepare_output_dir(path: str | Path, option: str = "--out", subdir: str | None = None,
                       force: bool = True) -> str | None:
    """:func:`check_output_dir`, then create the folder (and ``subdir`` in it); the one-line reason it
    cannot be used, or None."""
    why = check_output_dir(path, option, force)
    if why:
        return why
    target = Path(path) / subdir if subdir else Path(path)
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"{option} {path}: {exc.strerror or exc}"
    return None
