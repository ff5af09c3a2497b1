"""The CLI tried with bad input and Ctrl-C (issue 8): atomic output folders, SIGINT at several moments
of a real ``fwswarm sim`` process, --out checked before flying, binary mission files."""

from __future__ import annotations

import io
import json
import logging
import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.cli.main import main
from gcs.report.outputs import INCOMPLETE_MARKER, OutputStaging, atomic_write_text, check_output_dir

TINY = {
    "name": "tiny-robust",
    "seed": 5,
    "structure": {"a": 2, "b": 2, "block_size": [3, 3], "spacing": [1.5, 1.5]},
    "reference": {"start_centre": [25.0, -5.0], "velocity": [0.24, 0.32]},
    "time": {"dt": 0.05, "t_end": 20.0, "log_every": 2},
    "obstacles": {"circles": [{"centre": [29.0, 1.0], "radius": 1.0}]},
}
FIGURES = {"speed.png", "position_error.png", "paths.png", "energy.png", "planner.png", "energy.npz"}
ALL_FILES = FIGURES | {"metrics.json", "trajectory.npz"}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tiny_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("mission") / "tiny.yaml"
    p.write_text(yaml.safe_dump(TINY))
    return p


@pytest.fixture()
def png_file(tmp_path: Path) -> Path:
    p = tmp_path / "mission.png"
    p.write_bytes(PNG_MAGIC + b"\x00\x00\x00\rIHDR\x00\x00\x00\x10" + bytes(range(256)))
    return p


def _check_folder(out: Path) -> int:
    """Assert ``out`` holds one complete run (every file whole and of the same run); return its seed."""
    names = {p.name for p in out.iterdir()}
    assert INCOMPLETE_MARKER not in names
    assert not [n for n in names if n.startswith(".")], f"temporary files left: {names}"
    assert names in (ALL_FILES, {"metrics.json", "trajectory.npz"}), names
    doc = json.loads((out / "metrics.json").read_text())
    with np.load(out / "trajectory.npz") as z:
        meta = json.loads(str(z["meta"]))
        assert z["log"].shape[1] == doc["n_uav"]
    assert meta["seed"] == doc["seed"]
    for n in names & FIGURES:
        data = (out / n).read_bytes()
        if n.endswith(".png"):
            assert data.startswith(PNG_MAGIC) and data.endswith(b"IEND\xaeB`\x82"), n
        else:
            with np.load(out / n) as z:
                assert z["t"].size > 0
    return int(doc["seed"])


def _sim_process(mission: Path, out: Path, seed: int, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "sim", str(mission), "--out", str(out),
                             "--seed", str(seed), *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _interrupt(proc: subprocess.Popen[str], out: Path, when: tuple[str, float]) -> tuple[int, str]:
    """Send SIGINT when ``when`` holds: ("after", s) of wall time, or ("writing", n): once ``n``
    temporary output files exist in ``out`` (the writing phase)."""
    kind, value = when
    t0 = time.monotonic()
    while proc.poll() is None and time.monotonic() - t0 < 120:
        if kind == "after" and time.monotonic() - t0 >= value:
            break
        if kind == "writing" and out.is_dir() and sum(p.name.startswith(".") for p in out.iterdir()) >= value:
            break
        time.sleep(0.002)
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    rc = proc.wait(timeout=60)
    return rc, proc.stderr.read() if proc.stderr else ""


def test_sigint_at_random_moments_never_leaves_a_mixed_or_truncated_folder(tiny_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    # a complete first run, timed: when does the writing start (the first temporary file)?
    proc = _sim_process(tiny_file, out, 1, "--force")
    t0 = time.monotonic()
    writing_at = None
    while proc.poll() is None:
        if writing_at is None and out.is_dir() and any(p.name.startswith(".") for p in out.iterdir()):
            writing_at = time.monotonic() - t0
        time.sleep(0.002)
    total = time.monotonic() - t0
    assert proc.wait() == 0 and writing_at is not None
    assert _check_folder(out) == 1
    rng = random.Random(8)
    # the earliest moment is a fifth of the way to the writing, not a fixed 0.2 s: on a loaded machine 0.2 s is
    # still inside Python's own start-up (`import logging` at the top of gcs/cli/main.py), where a Ctrl-C gives
    # the interpreter's traceback before the command can handle it (seen at a load average of ~15 on 2 cores)
    moments = [("after", 0.2 * writing_at), ("after", 0.9 * writing_at), ("writing", 1), ("writing", 3), ("writing", 6),
               ("after", rng.uniform(0.3, 1.0) * total), ("after", rng.uniform(0.3, 1.0) * total)]
    seeds = {1}
    outcomes = []
    for k, when in enumerate(moments):
        seed = 10 + k
        rc, err = _interrupt(_sim_process(tiny_file, out, seed, "--force"), out, when)
        assert "Traceback" not in err, err
        # 130, or killed by SIGINT (-2, which a shell reports as 130): CPython ends that way when the
        # KeyboardInterrupt passed through code run by PyRun_* (e.g. during an import), even if caught later
        assert rc in (0, 130, -signal.SIGINT), (when, rc, err)
        got = _check_folder(out)
        if rc != 0 and not (rc == -signal.SIGINT and not err and got == seed):  # (or died while exiting)
            lines = [ln for ln in err.splitlines() if ln.strip()]
            assert len(lines) == 1 and "interrupted" in lines[0], (when, rc, err)
        assert got in seeds | {seed}, (when, got)
        if rc != 0 and "were not changed" in err:
            assert got in seeds  # the previous complete outputs, untouched
        seeds.add(got)
        outcomes.append((when, rc, got))
    assert any(rc != 0 for _, rc, _ in outcomes), outcomes  # the test did interrupt runs
    # a complete run with fewer files replaces the whole set: no figure of an older run stays
    assert main(["sim", str(tiny_file), "--out", str(out), "--seed", "3", "--no-figures", "--force"]) == 0
    assert _check_folder(out) == 3 and not (out / "paths.png").exists()


# Code run where a real Ctrl-C landed and ended `fwswarm sim` with a traceback (found by sending SIGINT at 260 random
# moments: 3 of them): the process sends itself the SIGINT from inside the place, at the first figure.
_CTRL_C_INSIDE = {
    # a descriptor's __set_name__ while a module is imported (pyparsing's cached_property, in matplotlib's import):
    # the KeyboardInterrupt became "RuntimeError: Error calling __set_name__", exit 1
    "set_name-in-an-import": ("module", "class _D:\n"
                                        "    def __set_name__(self, owner, name):\n"
                                        "        os.kill(os.getpid(), signal.SIGINT)\n"
                                        "class _C:\n"
                                        "    d = _D()\n"),
    # a weakref callback (WeakKeyDictionary's, while drawing): "Exception ignored in ... Traceback", then exit 130;
    # a lambda, which no frame test recognises: the interpreter's unraisable hook has to
    "weakref-callback": ("call", "class _O:\n"
                                 "    pass\n"
                                 "_o = _O()\n"
                                 "_r = weakref.ref(_o, lambda _: os.kill(os.getpid(), signal.SIGINT))\n"
                                 "del _o\n"),
    "__del__": ("call", "class _O:\n"
                        "    def __del__(self):\n"
                        "        os.kill(os.getpid(), signal.SIGINT)\n"
                        "_O()\n"),
    # an object's construction cut short (pyparsing's Forward, building a grammar while drawing): its __del__ then
    # raised AttributeError, printed after the one line ("Exception ignored in: <function Forward.__del__ ...>")
    "half-built-object": ("call", "class _O:\n"
                                  "    def __init__(self):\n"
                                  "        os.kill(os.getpid(), signal.SIGINT)\n"
                                  "        self.expr = None\n"
                                  "    def __del__(self):\n"
                                  "        self.expr is None\n"
                                  "_O()\n"),
}


@pytest.mark.parametrize("where", sorted(_CTRL_C_INSIDE))
def test_a_ctrl_c_where_python_does_not_pass_it_on_still_ends_in_one_line(tmp_path: Path, where: str) -> None:
    """A Ctrl-C inside an interpreter callback or an import ends ``fwswarm sim`` as any other: exit 130, one line,
    no folder left (gcs.cli.interrupt). (Its own mission file, not the module's: these runs need not wait for the
    module's other tests on one worker.)"""
    tiny_file = tmp_path / "tiny.yaml"
    tiny_file.write_text(yaml.safe_dump(TINY))
    out = tmp_path / "run"
    how, code = _CTRL_C_INSIDE[where]
    probe = tmp_path / "ctrl_c_probe.py"
    probe.write_text("import os, signal, weakref\n" + code)
    run_probe = "import ctrl_c_probe" if how == "module" else f"exec({code!r})"
    driver = (f"import os, signal, sys, weakref\nsys.path.insert(0, {str(tmp_path)!r})\n"
              "from gcs.engine.jitcache import configure_jit_cache\nconfigure_jit_cache()\n"
              "import gcs.report.figures as figures\n_real = figures._pyplot\n"
              f"def _pyplot():\n    {run_probe}\n    return _real()\n"
              "figures._pyplot = _pyplot\nfrom gcs.cli.main import main\nsys.exit(main())\n")
    proc = subprocess.run([sys.executable, "-c", driver, "sim", str(tiny_file), "--out", str(out), "--seed", "2"],
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=300)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 130, proc.stderr
    assert len(lines) == 1 and "interrupted" in lines[0] and "were not changed" in lines[0], proc.stderr
    assert not out.exists()  # (the folder this run made, empty: removed)


def test_staging_commit_and_discard(tmp_path: Path) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / "metrics.json").write_text("old")
    (out / "paths.png").write_text("old figure")
    st = OutputStaging(out)
    st.path("metrics.json").write_text("new")
    st.discard()  # interrupted before the commit: the old files stay, no temporary file remains
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "paths.png"]
    assert (out / "metrics.json").read_text() == "old"
    st = OutputStaging(out)
    st.path("metrics.json").write_text("new")
    st.path("trajectory.npz")  # staged but never written: commit refuses, nothing is replaced
    with pytest.raises(FileNotFoundError, match="trajectory.npz"):
        st.commit()
    assert (out / "metrics.json").read_text() == "old"
    st.discard()
    st = OutputStaging(out)
    st.path("metrics.json").write_text("new")
    files = st.commit()
    assert set(files) == {"metrics.json"} and sorted(p.name for p in out.iterdir()) == ["metrics.json"]
    assert (out / "metrics.json").read_text() == "new"
    atomic_write_text(out / "metrics.json", "newer")
    assert (out / "metrics.json").read_text() == "newer" and len(list(out.iterdir())) == 1


def test_a_ctrl_c_during_the_clean_up_removes_every_temporary_file(tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """A second Ctrl-C while the staged files of an interrupted write are removed (``fwswarm sim`` re-raises a
    held one 50 ms later): every temporary file is still removed. (Seen under load: two left behind.)"""
    out = tmp_path / "o"
    st = OutputStaging(out)
    for name in ("metrics.json", "trajectory.npz", "energy.npz"):
        st.path(name).write_text("partial")
    real_unlink = Path.unlink
    sent: list[str] = []

    def unlink_then_ctrl_c(self: Path, missing_ok: bool = False) -> None:
        real_unlink(self, missing_ok=missing_ok)
        if not sent:
            sent.append(self.name)
            os.kill(os.getpid(), signal.SIGINT)  # (Python runs the handler at the next bytecode)

    monkeypatch.setattr(Path, "unlink", unlink_then_ctrl_c)
    escaped = False
    try:
        st.discard()
    except KeyboardInterrupt:  # (without the hold: raised after the first file, the others left)
        escaped = True
    finally:
        monkeypatch.undo()
    left = sorted(p.name for p in out.iterdir())
    assert sent and left == [], (escaped, left)


@pytest.mark.parametrize("make", ["file", "under-a-file", "proc"])
def test_bad_out_is_refused_before_flying(tiny_file: Path, tmp_path: Path, make: str,
                                          capsys: pytest.CaptureFixture[str],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    import gcs.engine.runner

    def must_not_fly(*a: object, **k: object) -> None:
        raise AssertionError("flew before checking --out")

    monkeypatch.setattr(gcs.engine.runner, "run_mission", must_not_fly)
    existing = tmp_path / "existing.txt"
    existing.write_text("keep me")
    out = {"file": existing, "under-a-file": existing / "run", "proc": Path("/proc/fwswarm-no/run")}[make]
    assert main(["sim", str(tiny_file), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--out" in err and str(out) in err, err
    assert existing.read_text() == "keep me"


def test_check_output_dir_accepts_new_nested_folders(tmp_path: Path) -> None:
    assert check_output_dir(tmp_path / "a" / "b") is None
    assert not (tmp_path / "a").exists()  # nothing created
    assert [p.name for p in tmp_path.iterdir()] == []


@pytest.mark.parametrize("argv", [["sim"], ["compare"], ["sweep"], ["vehicles", "--mission"]],
                         ids=["sim", "compare", "sweep", "vehicles"])
def test_binary_mission_file_is_one_line_exit_2(png_file: Path, argv: list[str],
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*argv, str(png_file)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(png_file) in err and "not UTF-8" in err, err


def test_mission_with_control_characters_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "nul.yaml"
    p.write_bytes(b"name: x\x00y\n")
    assert main(["sim", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(p) in err, err


def test_summary_table_is_not_cut_in_a_pipe(tiny_file: Path, tmp_path: Path) -> None:
    env = dict(os.environ)
    env.pop("COLUMNS", None)
    r = subprocess.run([sys.executable, "-m", "gcs.cli.main", "sim", str(tiny_file), "--out", str(tmp_path / "o"),
                        "--no-figures"], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    row = next(ln for ln in r.stdout.splitlines() if "planner: groups shifted" in ln)
    assert "largest offset" in row and "active" in row and row.rstrip()[-1] in "│|"  # whole row, one line


def test_fw_help_prints_only_the_help_lines() -> None:
    fw = Path(__file__).resolve().parents[1] / "fw"
    r = subprocess.run(["bash", str(fw), "help"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0
    lines = r.stdout.splitlines()
    assert lines[0].startswith("fwswarm front door") and all(not ln.startswith("set ") for ln in lines)
    assert any("./fw test" in ln for ln in lines) and not any("#" in ln[:1] for ln in lines)


def test_ctrl_c_during_the_renames_is_held_until_the_set_is_complete(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    import gcs.report.outputs as report

    out = tmp_path / "o"
    st = OutputStaging(out)
    for n in ("metrics.json", "trajectory.npz", "paths.png"):
        st.path(n).write_text(f"new {n}")
    real_replace = os.replace
    calls: list[str] = []

    def replace_and_interrupt(src: str | Path, dst: str | Path) -> None:
        real_replace(src, dst)
        calls.append(str(dst))
        if len(calls) == 2:  # after the marker and the first output: a real SIGINT to this process
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(report.os, "replace", replace_and_interrupt)
    # Ctrl-C as an interactive process has it (a process started in the background by a shell without job
    # control inherits SIGINT ignored, and an ignored SIGINT is rightly not held)
    prev = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(report.InterruptedAfterCommit) as info:
            st.commit()
    finally:
        signal.signal(signal.SIGINT, prev)
    assert set(info.value.files) == {"metrics.json", "trajectory.npz", "paths.png"}
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "paths.png", "trajectory.npz"]
    assert (out / "paths.png").read_text() == "new paths.png"


# ------------------------------------------------------------------------------------------ run folders (issue 17)
MINI = Path(__file__).resolve().parent / "mavlink" / "mini.yaml"
RUN_DIR = re.compile(r"^(?P<stem>.+-seed\d+)-(?P<stamp>\d{8}-\d{6})(-(?P<k>\d+))?$")


def _fwswarm(*args: str, cwd: Path, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, start_new_session=True)


def test_default_folder_is_new_for_each_run_and_named_in_the_summary(tiny_file: Path, tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["sim", str(tiny_file), "--no-figures", "--seed", "2"]) == 0
    first = capsys.readouterr().out
    assert main(["sim", str(tiny_file), "--no-figures", "--seed", "2"]) == 0  # same mission, same seed, same second
    second = capsys.readouterr().out
    runs = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert len(runs) == 2, runs
    for name in runs:
        got = RUN_DIR.match(name)
        assert got and got.group("stem") == "tiny-robust-ltm-seed2", name
        assert _check_folder(tmp_path / "runs" / name) == 2
    # the summary line names the folder it wrote
    assert f"runs/{runs[0]}" in " ".join(first.split()) and f"runs/{runs[1]}" in " ".join(second.split())
    # an interrupted or refused run leaves no empty folder behind; the names sort in the order of the runs
    assert runs == sorted(runs, key=lambda n: (RUN_DIR.match(n).group("stamp"), int(RUN_DIR.match(n).group("k") or 1)))


@pytest.mark.parametrize("command", ["sim", "compare", "sweep"])
def test_an_out_that_holds_a_run_is_refused_unless_force(command: str, tiny_file: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "held"
    extra = {"sim": ["--no-figures"], "compare": ["--seeds", "1", "--workers", "1"],
             "sweep": ["--seeds", "1", "--workers", "1", "--set", "law.eta=0.2"]}[command]
    assert main([command, str(tiny_file), "--out", str(out), *extra]) == 0
    before = {p.relative_to(out): p.stat().st_mtime_ns for p in out.rglob("*")}
    capsys.readouterr()
    assert main([command, str(tiny_file), "--out", str(out), *extra]) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and "--out" in lines[0] and str(out) in lines[0] and "--force" in lines[0], cap.err
    assert "fly" not in cap.out and "runs" not in cap.out  # refused before anything started
    assert {p.relative_to(out): p.stat().st_mtime_ns for p in out.rglob("*")} == before  # nothing touched
    assert main([command, str(tiny_file), "--out", str(out), "--force", *extra]) == 0


def test_run_and_gcs_refuse_a_held_out_before_starting_anything(tmp_path: Path) -> None:
    out = tmp_path / "held"
    out.mkdir()
    (out / "metrics.json").write_text("{}")
    for cmd in (["run", str(MINI), "--no-dashboard"], ["gcs", str(MINI), "--no-dashboard", "--vehicles",
                                                       "udpout:127.0.0.1:40000-40017"]):
        t0 = time.monotonic()
        proc = _fwswarm(*cmd, "--out", str(out), cwd=tmp_path, timeout=60)
        assert proc.returncode == 2, (cmd, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and str(out) in lines[0] and "--force" in lines[0], proc.stderr
        assert sorted(p.name for p in out.iterdir()) == ["metrics.json"], cmd  # no logs/, no mission.yaml: no child
        assert time.monotonic() - t0 < 60
    assert not (tmp_path / "runs").exists()


def test_sim_takes_t_end_as_run_does(tiny_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from gcs.cli.main import build_parser

    assert main(["sim", str(tiny_file), "--t-end", "5", "--no-figures", "--out", str(tmp_path / "a")]) == 0
    doc = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert doc["sim_time_s"] == pytest.approx(5.0)
    with np.load(tmp_path / "a" / "trajectory.npz") as z:
        assert float(z["t"][-1]) == pytest.approx(5.0)
    capsys.readouterr()
    for bad in ("-1", "nan", "0"):
        assert main(["sim", str(tiny_file), "--t-end", bad, "--out", str(tmp_path / "b")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--t-end" in err[0] and str(tiny_file) in err[0], err
    assert not (tmp_path / "b").exists()
    # the options of one flight are the same for sim and run
    parsers = dict(build_parser()._subparsers._group_actions[0].choices)  # type: ignore[union-attr]

    def opts(name: str) -> set[str]:
        return {o for a in parsers[name]._actions for o in a.option_strings}

    shared = {"--seed", "--method", "--t-end", "--out", "--force", "--no-figures"}
    assert shared <= opts("sim") and shared <= opts("run"), (shared - opts("sim"), shared - opts("run"))
    assert {"--out", "--force"} <= opts("compare") and {"--out", "--force"} <= opts("sweep")
    assert {"--out", "--force"} <= opts("gcs")


def test_a_short_run_logs_its_bring_up_in_every_process_log(tmp_path: Path) -> None:
    """``fwswarm run`` (tests/mavlink/mini.yaml, 5 s): logs/gcs.log and each controller log hold the bring-up
    steps, one line each; the default folder is new and named in the summary line."""
    proc = _fwswarm("run", str(MINI), "--no-dashboard", "--no-figures", "--t-end", "5", cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (out,) = (tmp_path / "runs").iterdir()
    assert RUN_DIR.match(out.name) and out.name.startswith("mini-ltm-mavlink-seed1-"), out.name
    assert f"outputs in runs/{out.name}" in proc.stdout, proc.stdout[-2000:]
    gcs = (out / "logs" / "gcs.log").read_text()
    for step in ("ground station: mission mini (ltm, seed 1), 18 aircraft in 2 groups", "links open: 18 vehicles",
                 "started 1 controller processes" if "started 1 " in gcs else "controller processes for 2 groups",
                 "every vehicle identified", "every controller assigned", "flight ended (end) at t = 5.00 s",
                 "outputs written to"):
        assert step in gcs, (step, gcs[-3000:])
    assert all(" INFO " in ln or " WARNING " in ln or " ERROR " in ln or ln.startswith("fwswarm")
               for ln in gcs.splitlines() if ln.strip()), gcs[-3000:]
    ctl_logs = sorted((out / "logs").glob("controller-*.log"))
    assert ctl_logs
    for path in ctl_logs:
        text = path.read_text()
        for step in ("mission mini loaded, assignment", "compiled kernels ready after", "hosting ", "stopped ("):
            assert step in text, (path.name, step, text[-2000:])


def test_repeated_warnings_are_folded_into_one_line_with_a_count() -> None:
    from gcs.controller.host import FoldRepeats

    fold = FoldRepeats(window_s=5.0)
    stream = io.StringIO()
    handler = logging.StreamHandler(stream)
    handler.addFilter(fold)
    lg = logging.getLogger("test.fold")
    lg.propagate = False
    lg.addHandler(handler)
    lg.setLevel(logging.INFO)
    try:
        t0 = time.time()

        def emit(level: int, msg: str, *args: object, at: float) -> None:
            rec = lg.makeRecord(lg.name, level, __file__, 0, msg, args, None)
            rec.created = t0 + at
            lg.handle(rec)

        for k in range(360):  # 360 aircraft, the same warning within a second
            emit(logging.WARNING, "aircraft %d: controller silent for 5 s", k, at=k / 360)
        emit(logging.INFO, "group %d up", 3, at=0.5)  # INFO is never folded
        emit(logging.INFO, "group %d up", 4, at=0.6)
        emit(logging.WARNING, "aircraft %d: controller silent for 5 s", 7, at=6.0)
    finally:
        lg.removeHandler(handler)
    lines = stream.getvalue().splitlines()
    assert lines == ["aircraft 0: controller silent for 5 s", "group 3 up", "group 4 up",
                     "aircraft 7: controller silent for 5 s (and 359 more like this in the 5 s before)"], lines
    assert fold.pending() == []
    emit_more = lg.makeRecord(lg.name, logging.WARNING, __file__, 0, "aircraft %d: controller silent for 5 s", (8,),
                              None)
    emit_more.created = t0 + 6.5
    assert not fold.filter(emit_more) and len(fold.pending()) == 1
