"""Numba kernels on bare SI arrays (see kernels.py). Nothing here imports from softcli above it.

`ensure_compiled()` tells the user, once, that the first run compiles the kernels; numba keeps
them on disk (cache=True) so later runs only load them.

Start-up: the first call of any numba function, cached or not, builds numba's compiler context,
and that imports `scipy.linalg.cython_blas` only to check that a BLAS exists -- which runs all of
`scipy.linalg/__init__` (about 0.25 s, a quarter of a cached `softcli fk`). The kernels use no
BLAS. `_preload_cython_blas()` loads that one real extension module from its file beforehand (about
15 ms), so numba finds it in `sys.modules`; it is the same module scipy would load, so numba code
that does use BLAS, and a later `import scipy.linalg`, work as before (tests/test_speed_paths.py).
"""
import importlib.machinery
import importlib.util
import os
import sys

_checked = False

_BLAS = "scipy.linalg.cython_blas"


def _preload_cython_blas() -> bool:
    """Load scipy's `cython_blas` extension alone, without running `scipy/linalg/__init__`.

    Returns True when the module is (now) in `sys.modules`. Any surprise -- scipy missing, another
    layout -- leaves everything as it was: numba then imports it the usual, slower way.
    """
    if _BLAS in sys.modules:
        return True
    if "scipy.linalg" in sys.modules:
        return False  # already paid for; numba's own import of the submodule is then cheap
    try:
        spec = importlib.util.find_spec("scipy")
        if spec is None or not spec.submodule_search_locations:
            return False
        root = list(spec.submodule_search_locations)[0]
        folder = os.path.join(root, "linalg")
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = os.path.join(folder, "cython_blas" + suffix)
            if os.path.isfile(path):
                break
        else:
            return False
        if importlib.machinery.PathFinder.find_spec("scipy.linalg", [root]) is None:
            return False  # scipy.linalg not importable the plain way: leave it all to numba
        blas_spec = importlib.util.spec_from_file_location(_BLAS, path)
        module = importlib.util.module_from_spec(blas_spec)
        sys.modules[_BLAS] = module
        try:
            blas_spec.loader.exec_module(module)
        except BaseException:
            sys.modules.pop(_BLAS, None)
            raise
        sys.meta_path.insert(0, _AttachBlas)
        return True
    except Exception:  # pragma: no cover - an unusual scipy: numba imports it itself
        return False


class _AttachBlas:
    """A one-shot import finder: when `scipy.linalg` is imported later, it gets its `cython_blas`
    attribute, as a normal import of the submodule would have set it."""

    @classmethod
    def find_spec(cls, name, path=None, target=None):
        if name != "scipy.linalg":
            return None
        sys.meta_path.remove(cls)
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            if _BLAS in sys.modules:
                module.cython_blas = sys.modules[_BLAS]

        spec.loader.exec_module = exec_module
        return spec


_preload_cython_blas()


def _cache_present(multiseg: bool = False) -> bool:
    try:
        # numba's own index: empty when missing or stale (source changed since it was written)
        # (forward only: every command that builds a model calls it; a command that never runs IK
        # would otherwise be told "compiling" on every run)
        if multiseg:  # (importing it drops its cache first when kernels.py changed under it)
            from . import multiseg_kernels

            return bool(multiseg_kernels.ms_forward._cache._cache_file._load_index())
        from . import kernels

        return bool(kernels.forward._cache._cache_file._load_index())
    except Exception:  # pragma: no cover - numba internals moved: just say nothing
        return True


_checked_multiseg = False


def ensure_compiled(multiseg: bool = False) -> None:
    """Print a one-line notice on stderr when the kernels are about to be compiled (multiseg: the
    multi-segment kernels of multiseg_kernels.py, which compile apart from the single-segment ones)."""
    global _checked, _checked_multiseg
    if multiseg:
        if _checked_multiseg:
            return
        _checked_multiseg = True
    elif _checked:
        return
    else:
        _checked = True
    if not _cache_present(multiseg):
        print(f"softcli: compiling the solver kernels{' (multi-segment)' if multiseg else ''} (first run only, "
              "about a minute; cached on disk afterwards)...", file=sys.stderr, flush=True)
