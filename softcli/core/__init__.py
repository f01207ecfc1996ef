"""Numba kernels on bare SI arrays (see kernels.py). Nothing here imports from softcli above it.

`ensure_compiled()` tells the user, once, that the first run compiles the kernels; numba keeps
them on disk (cache=True) so later runs only load them.
"""
import sys

_checked = False


def _cache_present() -> bool:
    from . import kernels

    try:
        # numba's own index: empty when missing or stale (source changed since it was written)
        # (forward only: every command that builds a model calls it; a command that never runs IK
        # would otherwise be told "compiling" on every run)
        return bool(kernels.forward._cache._cache_file._load_index())
    except Exception:  # pragma: no cover - numba internals moved: just say nothing
        return True


def ensure_compiled() -> None:
    """Print a one-line notice on stderr when the kernels are about to be compiled."""
    global _checked
    if _checked:
        return
    _checked = True
    if not _cache_present():
        print("softcli: compiling the solver kernels (first run only, about a minute; "
              "cached on disk afterwards)...", file=sys.stderr, flush=True)
