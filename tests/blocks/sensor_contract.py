"""Shared checks of the additive-noise sensors (accelerometer, potentiometer): m = s + bias + std w,
one standard normal per runner step (paper-notes, sensors item).

References: the normal law itself (mean within 5 standard errors, variance within the
chi-square quantiles at 1e-6), and the hand form m = s + bias + std w. Each sensor's test file
subclasses :class:`SensorContract` with its type, input port and default std.
"""

import inspect
import math
import textwrap

import numpy as np
import pytest
import yaml
from pydantic import ValidationError
from scipy import stats

from runner.api import simulate
from runner.block import get_block_class
from runner.testing import as_batch, make, out


def check_normal(e, mean, std):
    """e ~ N(mean, std^2) iid: the sample mean and variance within bounds derived here."""
    n = len(e)
    assert abs(e.mean() - mean) < 5 * std / math.sqrt(n)
    s2 = e.var(ddof=1)
    lo, hi = stats.chi2.ppf([1e-6, 1 - 1e-6], n - 1) / (n - 1)
    assert lo * std**2 < s2 < hi * std**2


class SensorContract:
    TYPE: str
    IN: str
    STD: float

    def test_default_noise_is_the_paper_notes_value(self):
        s = make(self.TYPE)
        assert s.params.std == self.STD and s.params.bias == 0.0 and s.params.seed is None
        assert s.noise == ("w",) and s.states == () and s.sample_time is None

    def test_output_is_true_plus_bias_plus_std_w(self):
        s = make(self.TYPE, std=2 * self.STD, bias=0.3 * self.STD)
        for a, w in [(0.0, 0.0), (1.7, 0.0), (-0.4, 1.0), (0.02, -3.2)]:
            (m,) = out(s, 0.0, (), (a,), w=(w,))
            assert m == pytest.approx(a + 0.3 * self.STD + 2 * self.STD * w, rel=1e-14, abs=1e-300)

    def test_noise_statistics_match_the_parameters(self):
        std, bias, n = 1.5 * self.STD, -0.7 * self.STD, 200_000
        s = make(self.TYPE, std=std, bias=bias)
        rng = np.random.default_rng(77)
        a = np.sin(np.linspace(0, 50, n))  # any true signal
        (m,) = out(s, 0.0, (), (a,), w=(rng.standard_normal(n),))  # the batch path, n at once
        check_normal(m - a, bias, std)

    def test_declared_feedthrough_and_exact_pass_through(self):
        s = make(self.TYPE)
        assert s.feedthrough_of("m") == frozenset([self.IN])
        (m0,) = out(s, 0.0, (), (0.25,), w=(0.8,))
        (m1,) = out(s, 0.0, (), (0.25 + 0.125,), w=(0.8,))
        assert m1 - m0 == pytest.approx(0.125, rel=1e-12)

    def test_floats_and_batch_arrays_agree(self):
        s = make(self.TYPE, bias=0.1)
        rng = np.random.default_rng(1)
        a, w = rng.normal(size=6), rng.normal(size=6)
        (mb,) = out(s, 0.0, (), (a,), w=(w,))
        for k in range(6):
            (mf,) = out(s, 0.0, (), (float(a[k]),), w=(float(w[k]),))
            assert type(mf) is float and mb[k] == pytest.approx(mf, rel=1e-15, abs=0)
        (mr,) = out(s, 0.0, (), as_batch((0.5,), 3), w=as_batch((1.0,), 3))
        assert np.all(mr == out(s, 0.0, (), (0.5,), w=(1.0,))[0])

    @pytest.mark.parametrize(
        "bad", [dict(std=-1e-3), dict(std="loud"), dict(seed=-2), dict(bias="x"), dict(sigma=0.1)]
    )
    def test_bad_parameters_rejected(self, bad):
        with pytest.raises(ValidationError):
            make(self.TYPE, **bad)

    def sensed(self, params, t_end=20.0, dt=1e-3, seed=0, second=None):
        blocks = {
            "sig": {"type": "sine", "params": {"amplitude": 3 * self.STD, "frequency_hz": 2.0}},
            "s": {"type": self.TYPE, "params": params},
        }
        conns = [{"from": "sig.y", "to": f"s.{self.IN}"}]
        if second is not None:
            blocks["s2"] = {"type": self.TYPE, "params": second}
            conns.append({"from": "sig.y", "to": f"s2.{self.IN}"})
        return simulate(
            {
                "name": "sensor",
                "sim": {"t_end": t_end, "dt": dt, "seed": seed},
                "blocks": blocks,
                "connections": conns,
            }
        )

    def test_through_the_runner_one_fresh_draw_per_step_and_seeds(self):
        res = self.sensed({"seed": 4, "bias": 2 * self.STD}, second={"seed": 5})
        assert res.status == "ok"
        e = res["s.m"][:, 0] - res["sig.y"][:, 0]
        check_normal(e, 2 * self.STD, self.STD)
        n = len(e)
        c = e - e.mean()
        assert abs(np.dot(c[1:], c[:-1]) / np.dot(c, c)) < 5 / math.sqrt(n)  # white: no lag-1 correlation
        e2 = res["s2.m"][:, 0] - res["sig.y"][:, 0]
        assert abs(np.corrcoef(e, e2)[0, 1]) < 5 / math.sqrt(n)  # own streams, independent
        # same own seed: same noise, whatever the run seed; another seed: other noise
        again = self.sensed({"seed": 4, "bias": 2 * self.STD}, seed=123)
        assert np.array_equal(again["s.m"], res["s.m"])
        other = self.sensed({"seed": 6, "bias": 2 * self.STD})
        assert not np.allclose(other["s.m"], res["s.m"])
        # the per-sample std does not depend on the step
        coarse = self.sensed({"seed": 4}, dt=1e-2, t_end=200.0)
        check_normal(coarse["s.m"][:, 0] - coarse["sig.y"][:, 0], 0.0, self.STD)

    def test_docstring_yaml_example_builds_the_block(self):
        doc = inspect.getdoc(get_block_class(self.TYPE))
        snippet = doc.split(".. code-block:: yaml", 1)[1].split("\n\n", 2)[1]
        entries = yaml.safe_load(textwrap.dedent(snippet))
        (spec,) = [e for e in entries.values() if e["type"] == self.TYPE]
        make(self.TYPE, **spec.get("params", {}))
