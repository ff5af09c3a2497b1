"""Test-suite setup.

* A source-keyed numba cache (see gcs/engine/jitcache.py) before numba loads. Parallel workers
  (pytest-xdist) share it safely: numba writes each cache file to a temporary name and renames it
  into place, so a worker sees either no entry (and compiles) or a whole one.
* With pytest-xdist (``./fw test`` runs ``-n auto --dist loadgroup``), every test of a module that uses
  a module-scoped fixture (a full ``fwswarm run`` shared by several tests, a computed baseline) goes to
  one worker, so that fixture is built once and not once per worker.
* The numba cache is filled once before the tests start (:func:`pytest_sessionstart`).
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from gcs.engine.jitcache import configure_jit_cache

configure_jit_cache()
logger = logging.getLogger(__name__)


def _shared_fixture_group(item: pytest.Item) -> str | None:
    """The xdist group of ``item``: the first session-scoped fixture of the test suite's own conftest files it
    uses (a run several modules check), else its module if it uses a module- or package-scoped fixture."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return None
    scopes = {name: defs[-1] for name, defs in info.name2fixturedefs.items() if defs}
    tests = str(Path(__file__).parent)
    for name in info.names_closure:
        d = scopes.get(name)
        if d is not None and d.scope == "session" and str(getattr(d, "baseid", "")) != "" \
                and str(Path(str(item.config.rootpath), d.baseid)).startswith(tests):
            return f"session-fixture:{name}"
    if any(d.scope in ("module", "package") for d in scopes.values()):
        return f"module-fixture:{item.nodeid.split('::', 1)[0]}"
    return None


# Seconds each test took (setup + call + teardown) in a recorded run of the suite: the longest work units start
# first (with ``--no-loadscope-reorder`` xdist hands them out in this order), so that the run does not end waiting
# for one long test started last. Record it again with ``FW_TEST_DURATIONS=write ./fw test``.
DURATIONS = Path(__file__).parent / "durations.json"
_DEFAULT_DURATION = 1.0  # s: a test not in the record yet


def _group_of(item: pytest.Item) -> str:
    m = item.get_closest_marker("xdist_group")
    if m is None:
        return item.nodeid
    return str(m.args[0] if m.args else m.kwargs.get("name", item.nodeid))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Group the tests that share an expensive fixture onto one xdist worker (``--dist loadgroup``), then order
    the work units longest first (:data:`DURATIONS`; a unit keeps its tests' order)."""
    if not config.pluginmanager.hasplugin("xdist"):
        return
    for item in items:
        group = _shared_fixture_group(item)
        if group is not None and not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(group))
    try:
        known = {str(k): float(v) for k, v in json.loads(DURATIONS.read_text(encoding="utf-8")).items()}
    except (OSError, ValueError, AttributeError):
        known = {}
    unit_s: dict[str, float] = {}
    first: dict[str, int] = {}
    for k, item in enumerate(items):
        g = _group_of(item)
        unit_s[g] = unit_s.get(g, 0.0) + known.get(item.nodeid, _DEFAULT_DURATION)
        first.setdefault(g, k)
    order = {item.nodeid: k for k, item in enumerate(items)}
    items.sort(key=lambda it: (-unit_s[_group_of(it)], first[_group_of(it)], order[it.nodeid]))


class _DurationRecorder:
    """``FW_TEST_DURATIONS=write``: every test's seconds (all phases) into :data:`DURATIONS` at the end."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        self.seconds[report.nodeid] = round(self.seconds.get(report.nodeid, 0.0) + float(report.duration), 2)

    def pytest_sessionfinish(self, session: pytest.Session, exitstatus: int) -> None:
        if self.seconds:
            DURATIONS.write_text(json.dumps(dict(sorted(self.seconds.items())), indent=0) + "\n", encoding="utf-8")


def pytest_configure(config: pytest.Config) -> None:
    if os.environ.get("FW_TEST_DURATIONS") == "write" and not hasattr(config, "workerinput"):
        config.pluginmanager.register(_DurationRecorder(), "fwswarm-durations")


# What compiles every numba kernel the suite's processes use, run once before the tests (in parallel). Without
# it the first tests of a fresh checkout compile the same kernels in every process they start at once (16 s of
# CPU each for the controller's law and the simulator's fleet step, measured), and on a loaded machine a run's
# controllers then miss the simulator's start timeout.
_WARM_UP = (
    ("controller kernels", ["-c", "from gcs.controller.group import warm_up; warm_up()"]),
    ("simulator kernels", ["-c", "from vehicle_sim.cli import _warm_up; from vehicle_sim.config import SimConfig; "
                                 "_warm_up(SimConfig(count=2))"]),
    ("in-process engine", ["-m", "gcs.cli.main", "sim", str(Path(__file__).parent / "mavlink" / "mini.yaml"),
                           "--no-figures", "--out"]),
)
_WARM_UP_FLIGHT = ("a MAVLink run", ["-m", "gcs.cli.main", "run", str(Path(__file__).parent / "mavlink" / "mini.yaml"),
                                     "--t-end", "3", "--no-dashboard", "--no-figures", "--tlog", "none", "--out"])
"""After :data:`_WARM_UP`: a short lockstep flight of simulator, station and controllers, which compiles the kernels
only their per-frame paths call (the receive batches, the setpoint intake) before a timed test needs them."""
WARM_UP_LIMIT = 900.0  # wall s for each stage (measured for the first: 80 s with a cold cache under a load average of 18)


def _warm_stamp() -> Path | None:
    """The file that says the numba cache was filled for these very source files (numba keys its entries by a
    source file's path, modification time and size): None if the cache folder is not ours."""
    import hashlib
    import os

    from gcs.engine.jitcache import jit_sources

    folder = os.environ.get("NUMBA_CACHE_DIR")
    if not folder:
        return None
    h = hashlib.sha256(sys.version.encode())
    for path in jit_sources():
        st = path.stat()
        h.update(f"{path}:{st.st_mtime_ns}:{st.st_size}".encode())
    return Path(folder) / f".warm-{h.hexdigest()[:16]}"


def _warm_jit_cache() -> None:
    """Fill the numba cache (:data:`_WARM_UP` in parallel, then :data:`_WARM_UP_FLIGHT`) in child processes unless it
    was filled for these sources (10 s of CPU even when every kernel is cached: three imports and two flights); a
    failure is logged, never fatal (the tests that use the failing part will then say what is wrong)."""
    stamp = _warm_stamp()
    if stamp is not None and stamp.exists():
        return
    ok = True
    with tempfile.TemporaryDirectory(prefix="fwswarm-warm-") as tmp:
        for stage in (_WARM_UP, (_WARM_UP_FLIGHT,)):
            if ok:
                ok = _warm_stage(stage, Path(tmp))
    if ok and stamp is not None:
        try:
            stamp.touch()
        except OSError:
            pass


def _warm_stage(stage: tuple[tuple[str, list[str]], ...], tmp: Path) -> bool:
    """Run the commands of ``stage`` at once (an ``--out`` last gets a folder of its own under ``tmp``) and wait for
    all of them, :data:`WARM_UP_LIMIT` s at most; False (logged) if one failed or ran out of time."""
    ok = True
    deadline = time.monotonic() + WARM_UP_LIMIT
    procs = []
    for what, args in stage:
        cmd = [sys.executable, *args] + ([str(tmp / what.replace(" ", "-"))] if args[-1] == "--out" else [])
        procs.append((what, subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)))
    for what, proc in procs:
        try:
            _, err = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            logger.warning("numba warm-up (%s) took longer than %.0f s; stopped", what, WARM_UP_LIMIT)
            ok = False
            continue
        if proc.returncode != 0:
            logger.warning("numba warm-up (%s) failed (exit %d): %s", what, proc.returncode,
                           err.strip().splitlines()[-1:] or "")
            ok = False
    return ok


def pytest_sessionstart(session: pytest.Session) -> None:
    """Warm the numba cache once, in the main process before any xdist worker starts (not in the workers)."""
    if hasattr(session.config, "workerinput") or session.config.option.collectonly:
        return
    _warm_jit_cache()
