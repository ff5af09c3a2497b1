"""Safe on-disk cache for the numba-compiled kernels.

Numba's own cache invalidates a compiled function only when *its* source file changes,
not when a function it calls (in another module) changes, so a stale engine can survive an
edit of ``swarm/law.py``. :func:`configure_jit_cache` points ``NUMBA_CACHE_DIR`` at a
directory keyed by a hash of every source file that holds compiled code, so any edit
gives a fresh cache. It must run before numba is imported; the CLI, the test suite and
the benchmarks call it first thing. Importing this module has no side effects.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

__all__ = ["configure_jit_cache", "jit_source_hash", "jit_sources", "preload_blas_probe"]

_JIT_PACKAGES = ("protocol", "swarm", "vehicle_sim", "gcs")


def jit_sources() -> list[Path]:
    """The source files, in every package and sub-package, that hold compiled code (mention numba)."""
    root = Path(__file__).resolve().parents[2]  # the folder that holds the packages (gcs/engine/jitcache.py)
    return [path for pkg in _JIT_PACKAGES for path in sorted((root / pkg).rglob("*.py"))
            if b"numba" in path.read_bytes()]


def jit_source_hash() -> str:
    """SHA-256 (first 16 hex digits) over the sources that hold compiled code (:func:`jit_sources`)."""
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for path in jit_sources():
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def configure_jit_cache(base: str | os.PathLike[str] | None = None) -> Path | None:
    """Set ``NUMBA_CACHE_DIR`` to ``<base>/numba-<source hash>`` unless already set.

    Args:
        base: cache root; default ``$XDG_CACHE_HOME/fwswarm`` or ``~/.cache/fwswarm``.

    Returns:
        The directory used, or None if numba was already imported or the variable was set
        by the user (then numba's defaults or the user's choice apply).
    """
    if "NUMBA_CACHE_DIR" in os.environ or "numba" in sys.modules:
        return None
    if base is None:
        base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "fwswarm"
    path = Path(base) / f"numba-{jit_source_hash()}"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    os.environ["NUMBA_CACHE_DIR"] = str(path)
    return path


def preload_blas_probe() -> bool:
    """Load ``scipy.linalg.cython_blas`` by itself, without the ``scipy.linalg`` package, before numba needs it.

    Numba's first compile or cache load (every process that runs a kernel) imports ``numba.np.arraymath``, which
    checks that a BLAS exists with ``import scipy.linalg.cython_blas``: that imports all of ``scipy.linalg`` first,
    0.23-0.28 s of CPU in a process that never uses it (the simulator, every controller host; measured). Loaded
    here as the extension module it is, the check finds it in ``sys.modules`` and costs 0.02 s; numba's answer
    and the module are the same (a later ``import scipy.linalg`` picks it up as its submodule). Does nothing when
    numba or ``scipy.linalg`` is already imported or scipy is not installed.

    Returns:
        True when the module was loaded here.
    """
    name = "scipy.linalg.cython_blas"
    if "numba" in sys.modules or "scipy.linalg" in sys.modules or name in sys.modules:
        return False
    import importlib.machinery
    import importlib.util

    try:
        import scipy
    except ImportError:
        return False
    folder = Path(scipy.__file__).parent / "linalg"
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = folder / f"cython_blas{suffix}"
        if path.is_file():
            break
    else:
        return False
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        return False
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception:  # (then numba's own import does it the usual way)
        del sys.modules[name]
        return False
    return True

