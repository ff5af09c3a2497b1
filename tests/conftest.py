"""Test-suite setup: a source-keyed numba cache (see gcs/engine/jitcache.py) before numba loads."""

from gcs.engine.jitcache import configure_jit_cache

configure_jit_cache()
