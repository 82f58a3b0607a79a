"""Which SIMD path the C++ kernel's hot loops run with (docs/design.md §9, "SIMD paths").

Every path gives the same results bit for bit; the environment variable ``COBOTSAFE_SIMD`` (``portable``,
``avx2``, ``avx512``; unset or ``auto``: the best the CPU has) forces one, read once per process, so that the
tests can run every path the machine has. A path the CPU lacks, or an unknown name, runs a lower path and is
reported with a RuntimeWarning when the package is imported.
"""

from __future__ import annotations

import os
import warnings

from . import _core

SIMD_PATHS = ("portable", "avx2", "avx512")  # lowest first


def simd_path() -> str:
    """The path the kernel runs in this process."""
    return _core.simd_path()


def best_simd_path() -> str:
    """The best path this CPU has."""
    return _core.best_simd_path()


def available_simd_paths() -> tuple:
    """The paths this CPU can run, lowest first (what COBOTSAFE_SIMD may name)."""
    return SIMD_PATHS[: SIMD_PATHS.index(best_simd_path()) + 1]


def _warn_about_request() -> None:
    request = _core.simd_request()
    asked = os.environ.get("COBOTSAFE_SIMD")
    if request == "unsupported":
        warnings.warn(f"COBOTSAFE_SIMD={asked!r}: this CPU lacks that path; the kernel runs {simd_path()!r} "
                      f"(available: {', '.join(available_simd_paths())})", RuntimeWarning, stacklevel=3)
    elif request == "unknown":
        warnings.warn(f"COBOTSAFE_SIMD={asked!r} is not one of {', '.join(SIMD_PATHS)} or 'auto': the kernel "
                      f"runs {simd_path()!r}", RuntimeWarning, stacklevel=3)
