"""The engine: plan a :class:`~runner.diagram.System`, write its loop, compile it, run it.

:mod:`.plan` (the state layout and the stage plan, free of numbers and backend), :mod:`.values`
(the numbers per variant), :mod:`.emit` (the Python source of the loop), :mod:`.compile`
(plan + values + emit -> a :class:`Compiled`), :mod:`.run` (the run loop) and :mod:`.standalone`
(a saved loop run on its own). Print a loop with ``blockrun graph --code``.
"""

from .compile import SCALAR_LOOPS_UP_TO, Compiled, GroupedCompiled, compile_system
from .plan import Plan, plan_system
from .run import install_sigint, run
from .values import stream_seed

__all__ = [
    "compile_system",
    "Compiled",
    "GroupedCompiled",
    "SCALAR_LOOPS_UP_TO",
    "run",
    "install_sigint",
    "Plan",
    "plan_system",
    "stream_seed",
]
