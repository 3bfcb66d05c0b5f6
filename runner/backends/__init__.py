"""Alternative loop backends. The Python loop of :mod:`runner.engine` is the reference.

:mod:`runner.backends.numba_backend` compiles the same generated loop, calling the blocks' own
``output``/``derivatives``/``update`` functions, with numba (``numba_ops`` teaches numba the
functions of :mod:`runner.ops`).
"""
