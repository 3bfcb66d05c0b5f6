"""Load a compiled loop from numba's cache without setting up numba's compiler (a start-up cost).

Before numba loads a function from its on-disk cache it refreshes its target context: it imports
and registers the typing and lowering of everything numba can compile (``numba.np.arraymath``,
``numba.np.npyimpl``, the typed containers, ...), 0.2 s of a cached fig9 run's 0.3 s of loading
on this project's machine. Loading machine code needs none of it: the cached library is linked
already, and what it calls at run time (numba's C helpers, registered when the target context
is made, and the NRT, initialised here) is there without the registries.

:func:`light_cache_load` makes one dispatcher's next cache load skip that refresh. It only
changes what happens on a hit: when the cache has no entry for the call's types (a stale or
missing cache), numba compiles, and its compiler refreshes the context itself as always. The
machine code run is the same bytes either way (tests/test_numba_backend.py compares the loops
with the Python backend's bit for bit).
"""

from __future__ import annotations

import contextlib

__all__ = ["light_cache_load"]


@contextlib.contextmanager
def light_cache_load(dispatcher, enabled: bool = True):
    """Within the block, ``dispatcher`` loads from its cache without numba's registries.

    Parameters
    ----------
    dispatcher : numba.core.dispatcher.Dispatcher
        A function decorated with ``njit(cache=True)``.
    enabled : bool
        False: do nothing (numba's own load, with the refresh).
    """
    cache = getattr(dispatcher, "_cache", None)
    load = getattr(cache, "_load_overload", None)
    guard = getattr(cache, "_guard_against_spurious_io_errors", None)
    if not enabled or load is None or guard is None:  # (another numba: its own load, unchanged)
        yield
        return

    def load_overload(sig, target_context):
        from numba.core.runtime import rtsys  # noqa: PLC0415

        rtsys.initialize(target_context)  # the NRT, which compiled code allocating arrays calls
        with guard():
            return load(sig, target_context)

    cache.load_overload = load_overload
    try:
        yield
    finally:
        del cache.load_overload
