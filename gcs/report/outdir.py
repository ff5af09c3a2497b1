"""Checking and creating an output folder, with a one-line reason when it cannot be used. Nothing heavy is
imported here (``fwswarm run`` checks its ``--out`` before it starts the simulator)."""

from __future__ import annotations

import os
import re
import tempfile
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs.mission.schema import Mission

__all__ = ["folder_contents", "check_output_dir", "prepare_output_dir", "run_stem", "new_run_dir", "claim_output_dir",
           "release_if_empty", "default_run_dir"]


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


def run_stem(m: Mission, kind: str = "") -> str:
    """``<mission-name>-<method>[-<kind>]-seed<N>`` (the name made filesystem-safe), e.g.
    ``paper-b-obstacles-ltm-mavlink-seed1``: the start of a run's default folder name."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", m.name)
    return f"{safe}-{m.method}{f'-{kind}' if kind else ''}-seed{m.seed}"


def new_run_dir(stem: str, root: str | Path = "runs", now: datetime | None = None) -> Path:
    """Create and return a new, empty run folder ``<root>/<stem>-<YYYYMMDD-HHMMSS>`` (local time; ``-2``,
    ``-3``, ... appended when that name is taken, e.g. two runs started in the same second).

    Named this way, ``ls runs`` lists the runs of one mission, method and seed together and in the order they
    were started. The folder is created here (atomically: two processes never get the same one).

    Raises:
        OSError: the folder cannot be created (the reason in ``strerror``).
    """
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{stem}-{stamp}"
    base.parent.mkdir(parents=True, exist_ok=True)
    for k in range(1, 10_000):
        path = base if k == 1 else base.with_name(f"{base.name}-{k}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
    raise FileExistsError(f"{base}: every numbered variant is taken")


def claim_output_dir(out: str | None, force: bool, stem: str, option: str = "--out",
                     subdir: str | None = None) -> tuple[Path | None, str | None]:
    """The output folder of a command: ``out`` if given (refused when it already holds files, unless ``force``),
    else a new folder :func:`new_run_dir` ``(stem)`` under ``runs/``; created (with ``subdir``).

    Returns:
        (folder, None), or (None, the one-line reason it cannot be used).
    """
    if out:
        why = prepare_output_dir(out, option, subdir=subdir, force=force)
        return (None, why) if why else (Path(out), None)
    try:
        path = new_run_dir(stem)
        if subdir:
            (path / subdir).mkdir()
    except OSError as exc:
        return None, f"output folder runs/{stem}-*: cannot create it: {exc.strerror or exc}"
    return path, None


def release_if_empty(path: str | Path) -> None:
    """Remove the folder ``path`` if it is (still) empty: a run that wrote nothing leaves no folder behind."""
    try:
        Path(path).rmdir()
    except OSError:
        pass


def default_run_dir(m: Mission, root: str | Path = "runs") -> Path:
    """``runs/<mission-name>-<method>-seed<N>`` (the name made filesystem-safe): the fixed name earlier versions
    wrote every run of a mission to; a command's own default is now a new folder (:func:`new_run_dir`)."""
    return Path(root) / run_stem(m)
