"""BLAS and LAPACK for compiled loops without importing ``scipy.linalg`` (a start-up cost).

numba takes its BLAS and LAPACK from scipy's Cython modules ``scipy.linalg.cython_blas`` and
``scipy.linalg.cython_lapack``: its array library imports the first when numba sets up its
target (``numba.np.arraymath`` checks that BLAS is there), and compiled code that multiplies
matrices or inverts one (the Kalman filter) imports both by name when it first calls them.
Importing them imports the package ``scipy.linalg`` first, which imports much of scipy with it
(0.15-0.35 s on this project's machine, most of a cached fig9 run's compile time), none of which
the loop uses.

:func:`preload` loads the two extension modules from their files under their own names, so that
numba finds them in ``sys.modules`` and the package is not imported. They are the same modules
scipy would load (the same files, initialised the same way); if ``scipy.linalg`` is imported later
it finds them there, and gets them as its attributes ``cython_blas`` and ``cython_lapack`` as a
normal import gives them. Anything unexpected (another layout of scipy, a failed load) leaves
everything as it was: numba then imports ``scipy.linalg`` itself, as before.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys

__all__ = ["preload"]

PACKAGE = "scipy.linalg"
MODULES = ("cython_blas", "cython_lapack")


def _extension(folder: str, name: str) -> str | None:
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = os.path.join(folder, name + suffix)
        if os.path.isfile(path):
            return path
    return None


class _SetAttributes:
    """A finder that finds nothing: once ``scipy.linalg`` is imported, it sets the preloaded
    modules as its attributes (what importing them through the package does) and leaves."""

    def find_spec(self, name, path=None, target=None):
        if name != PACKAGE:
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            for m in MODULES:
                full = f"{PACKAGE}.{m}"
                if full in sys.modules and not hasattr(module, m):
                    setattr(module, m, sys.modules[full])

        spec.loader.exec_module = exec_module
        return spec


def preload() -> bool:
    """Load ``scipy.linalg.cython_blas`` and ``cython_lapack`` without ``scipy.linalg``.

    Returns True when both are in ``sys.modules`` afterwards. Does nothing when ``scipy.linalg``
    is imported already (or either module is), and never raises.
    """
    names = [f"{PACKAGE}.{m}" for m in MODULES]
    if PACKAGE in sys.modules or any(n in sys.modules for n in names):
        return all(n in sys.modules for n in names)
    try:
        import scipy  # noqa: PLC0415 - light; numba reads scipy.__config__ anyway

        folder = os.path.join(os.path.dirname(scipy.__file__), "linalg")
        paths = [_extension(folder, m) for m in MODULES]
        if None in paths:
            return False
        loaded = []
        try:
            for full, path in zip(names, paths):
                loader = importlib.machinery.ExtensionFileLoader(full, path)
                spec = importlib.util.spec_from_file_location(full, path, loader=loader)
                module = importlib.util.module_from_spec(spec)
                sys.modules[full] = module
                loaded.append(full)
                loader.exec_module(module)
        except BaseException:
            for full in loaded:
                sys.modules.pop(full, None)
            raise
    except Exception:  # noqa: BLE001 - numba imports scipy.linalg itself then, as it always did
        return False
    sys.meta_path.insert(0, _SetAttributes())
    return True
