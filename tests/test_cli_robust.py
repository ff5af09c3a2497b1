"""The CLI tried with bad input and Ctrl-C (issue 8): atomic output folders, SIGINT at several moments
of a real ``fwswarm sim`` process, --out checked before flying, binary mission files."""

from __future__ import annotations

import json
import os
import random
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
    proc = _sim_process(tiny_file, out, 1)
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
        rc, err = _interrupt(_sim_process(tiny_file, out, seed), out, when)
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
    assert main(["sim", str(tiny_file), "--out", str(out), "--seed", "3", "--no-figures"]) == 0
    assert _check_folder(out) == 3 and not (out / "paths.png").exists()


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
