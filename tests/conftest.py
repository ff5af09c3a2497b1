"""Test-suite setup: a source-keyed numba cache (see gcs/jitcache.py) before numba loads."""

from gcs.jitcache import configure_jit_cache

configure_jit_cache()
