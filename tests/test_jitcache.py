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


def test_the_blas_probe_loaded_alone_serves_numba_and_scipy() -> None:
    """preload_blas_probe: numba still finds its BLAS (a kernel with np.dot runs), without scipy.linalg imported;
    scipy.linalg imported afterwards works and has the same cython_blas module."""
    code = """
import sys
from gcs.engine.jitcache import preload_blas_probe
assert preload_blas_probe()
import numba, numpy as np
from numba.np import arraymath
assert arraymath._HAVE_BLAS and "scipy.linalg" not in sys.modules
f = numba.njit(lambda a, b: np.dot(a, b))
assert f(np.eye(3), np.arange(3.0)).tolist() == [0.0, 1.0, 2.0]
assert "scipy.linalg" not in sys.modules
import scipy.linalg, scipy.spatial
from scipy.linalg import cython_blas
assert cython_blas is sys.modules["scipy.linalg.cython_blas"]
assert scipy.linalg.solve(np.eye(2), np.ones(2)).tolist() == [1.0, 1.0]
assert scipy.spatial.cKDTree(np.eye(2)).query(np.zeros((1, 2)), k=1)[0][0] == 1.0
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]
