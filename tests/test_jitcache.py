"""The numba cache folder is keyed by every source file that holds compiled code, in sub-packages too."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

from gcs.engine.jitcache import jit_source_hash, jit_sources

ROOT = Path(__file__).resolve().parents[1]


def test_the_key_covers_every_file_that_imports_numba() -> None:
    importing = {p.relative_to(ROOT).as_posix() for pkg in ("protocol", "swarm", "vehicle_sim", "gcs")
                 for p in (ROOT / pkg).rglob("*.py") if b"import numba" in p.read_bytes() or b"from numba" in p.read_bytes()}
    got = {p.relative_to(ROOT).as_posix() for p in jit_sources()}
    assert {"gcs/engine/core.py", "swarm/law.py", "vehicle_sim/model.py"} <= importing
    assert importing <= got, importing - got
    assert jit_source_hash() != hashlib.sha256(b"").hexdigest()[:16]  # the key of no source at all


def test_a_fresh_process_uses_the_folder_of_this_source(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    code = ("from gcs.engine.jitcache import configure_jit_cache; import os, sys; "
            "configure_jit_cache(sys.argv[1]); print(os.environ['NUMBA_CACHE_DIR'])")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, env=env,
                         timeout=120, check=True).stdout.strip()
    assert out == str(tmp_path / f"numba-{jit_source_hash()}") and Path(out).is_dir()
