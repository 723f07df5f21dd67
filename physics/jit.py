"""The decorator of the engine's compiled functions that only compiled code calls."""

from __future__ import annotations

from numba import njit

#: ``njit(cache=True)`` for a function called from compiled code only: numba compiles no Python
#: (or C) entry point for it, which every compiled function otherwise has, unused there.
compiled_only = njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
