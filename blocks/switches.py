"""Switches that let a study hold a signal fixed without changing the diagram's structure."""

from __future__ import annotations

from runner import ops
from runner.block import Block, BlockParams, Port, param, register

__all__ = ["FixedSwitch"]


@register("fixed_switch")
class FixedSwitch(Block):
    """y = u, or the value ``fixed`` when it is set (a clean switch that holds a signal).

    With ``fixed: null`` (the default) the block passes its input through unchanged, bit for bit;
    with a number it outputs that number whatever the input. Used after the saturation of the
    adaptation chain to run the same controller with alpha held (``ctrl.alpha_sw.fixed: 0.25``),
    in one batch with adaptive variants (``fixed`` may be null in some variants and set in others).

    Parameters
    ----------
    fixed : float or None
        The value y is held at; None: y = u.

    Ports
    -----
    inputs: ``u``; outputs: ``y`` (reads ``u``). No states.

    Examples
    --------
    .. code-block:: yaml

        alpha_sw: {type: fixed_switch, params: {fixed: 0.5}}
    """

    class Params(BlockParams):
        fixed: float | None = param(None, "-", "the value y is held at (None: y = u)")

    inputs = (Port("u", description="the signal passed through when not held"),)
    outputs = (Port("y", description="u, or the fixed value"),)

    def prepare(self, params, dt):
        held = params.fixed is not None
        return {"held": held, "value": float(params.fixed) if held else 0.0}

    def output(self, t, x, u, p):
        if type(p.held) is bool:  # the same in every variant of the batch
            return (p.value if p.held else u[0],)
        return (ops.where(p.held > 0.5, p.value, u[0]),)
