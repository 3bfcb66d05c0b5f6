"""iso8608_road: the ISO 8608 random road as an exact Ornstein-Uhlenbeck step (paper, section 5.2).

The references are the road equation as the paper writes it,
q' = -2 pi f0 q + 2 pi n0 sqrt(Gq v) w, with w of two-sided PSD ``intensity``: its exact
discretisation by Van Loan's matrix exponential, its stationary variance and its spectrum. The
long statistical runs drive the block's ``update`` directly with our own numpy generator (fast,
a batch of independent roads at once); the seeding is checked through ``runner.api.simulate``.
"""

import math

import numpy as np
import pytest
import scipy.linalg as sl
import scipy.signal as ss
from pydantic import ValidationError

from runner.api import simulate
from runner.testing import as_batch, make, namespace, out, upd, x0


def road_ou(Gq, v=15.0, n0=0.1, n00=0.011, intensity=0.5):
    """(a, b): q' = -a q + b xi with xi of unit intensity, from the paper's road equation."""
    return 2 * math.pi * n00 * v, 2 * math.pi * n0 * math.sqrt(Gq * v) * math.sqrt(intensity)


def van_loan(a, b, dt):
    """Exact discretisation of q' = -a q + b xi: (phi, discrete noise variance)."""
    M = np.array([[a, b * b], [0.0, -a]]) * dt  # [[-A, G W G'], [0, A']] with A = -a
    F = sl.expm(M)
    phi = F[1, 1]
    return phi, phi * F[0, 1]


# -- the class table and the roughness ------------------------------------------------------
def test_class_table_is_iso8608():
    from blocks.road import ISO8608_CLASSES

    # ISO 8608 Table: geometric mean Gd(n0) at n0 = 0.1 cycles/m, in 1e-6 m^3
    iso = {"A": 16, "B": 64, "C": 256, "D": 1024, "E": 4096, "F": 16384, "G": 65536, "H": 262144}
    assert set(ISO8608_CLASSES) == set(iso)
    for c, g in iso.items():
        assert ISO8608_CLASSES[c] == pytest.approx(g * 1e-6, rel=1e-15)
        assert namespace(make("iso8608_road", road_class=c)).Gq == pytest.approx(g * 1e-6, rel=1e-15)
    assert namespace(make("iso8608_road", road_class="d")).Gq == pytest.approx(1024e-6)


def test_roughness_given_directly_and_the_paper_default():
    assert namespace(make("iso8608_road", Gq=3e-5)).Gq == 3e-5
    assert namespace(make("iso8608_road")).Gq == 512e-6  # the paper's "class C" (C/D boundary)
    assert make("iso8608_road").params.intensity == 0.5  # tuned default; the paper preset is 1


@pytest.mark.parametrize(
    "bad",
    [
        dict(road_class="Z"),
        dict(road_class="C", Gq=1e-4),
        dict(Gq=0.0),
        dict(Gq=-1e-4),
        dict(v=0.0),
        dict(v=-3.0),
        dict(n0=0.0),
        dict(n00=-0.01),
        dict(intensity=-1.0),
        dict(seed=-1),
        dict(speed=15.0),
    ],
)
def test_bad_parameters_rejected(bad):
    with pytest.raises(ValidationError):
        make("iso8608_road", **bad)


# -- the discretisation ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw,dt",
    [
        (dict(road_class="C"), 1e-3),
        (dict(road_class="A", v=30.0), 2e-4),
        (dict(Gq=512e-6, intensity=1.0), 5e-3),
        (dict(road_class="E", v=5.0, n00=0.02, n0=0.2), 1e-2),
    ],
)
def test_ou_step_is_the_exact_discretisation(kw, dt):
    road = make("iso8608_road", **kw)
    p = namespace(road, dt)
    prm = road.params
    a, b = road_ou(prm.gq, prm.v, prm.n0, prm.n00, prm.intensity)
    phi, qd = van_loan(a, b, dt)
    # one step from a known state with a known draw: q1 = phi q0 + sqrt(qd) w
    for q, w in [(0.0, 1.0), (0.01, 0.0), (-0.003, -2.5)]:
        (q1,) = upd(road, 0.0, (q,), (), w=(w,), dt=dt)
        assert q1 == pytest.approx(phi * q + math.sqrt(qd) * w, rel=1e-10, abs=1e-16)
    assert p.variance == pytest.approx(
        math.pi * prm.intensity * prm.gq * prm.n0**2 * prm.v / (prm.n00 * prm.v), rel=1e-12
    )


def test_random_walk_without_the_low_frequency_corner():
    dt = 1e-3
    road = make("iso8608_road", road_class="C", n00=0.0)
    (q1,) = upd(road, 0.0, (0.2,), (), w=(1.0,), dt=dt)
    b = 2 * math.pi * 0.1 * math.sqrt(256e-6 * 15.0 * 0.5)
    assert q1 == pytest.approx(0.2 + b * math.sqrt(dt), rel=1e-12)


def test_output_is_the_held_state_and_reads_no_noise():
    road = make("iso8608_road")
    assert road.inputs == () and road.feedthrough_of("zr") == frozenset()
    assert road.sample_time == 0.0 and road.noise == ("w",)
    assert x0(road) == (0.0,)
    assert out(road, 0.3, (0.0123,), (), w=(0.0,)) == out(road, 0.3, (0.0123,), (), w=(5.0,)) == (0.0123,)


def test_floats_and_batch_arrays_agree():
    road = make("iso8608_road", road_class="D")
    rng = np.random.default_rng(3)
    qs, ws = rng.normal(0, 0.02, 9), rng.normal(size=9)
    (qb,) = upd(road, 0.0, (qs,), (), w=(ws,))
    (yb,) = out(road, 0.0, (qs,), (), w=(ws,))
    for k in range(9):
        (qf,) = upd(road, 0.0, (float(qs[k]),), (), w=(float(ws[k]),))
        assert type(qf) is float
        assert qb[k] == pytest.approx(qf, rel=1e-15, abs=0)
        assert yb[k] == qs[k]
    (qr,) = upd(road, 0.0, as_batch((0.01,), 4), (), w=as_batch((0.5,), 4))
    assert np.all(qr == upd(road, 0.0, (0.01,), (), w=(0.5,))[0])


# -- long runs: spectrum and variance -------------------------------------------------------
@pytest.fixture(scope="module")
def long_run():
    """128 independent class-C roads, 200 s each at dt = 2 ms, started at 0 (first 10 s dropped)."""
    road = make("iso8608_road", road_class="C")
    dt, B, N, skip = 2e-3, 128, 100_000, 5_000
    p = namespace(road, dt)
    rng = np.random.default_rng(20240613)
    Q = np.empty((N, B), np.float32)
    q = np.zeros(B)
    chunk = 10_000
    for c in range(0, N, chunk):
        W = rng.standard_normal((chunk, B))
        for k in range(chunk):
            Q[c + k] = q
            (q,) = road.update(0.0, (q,), (), p, (W[k],))
    return Q[skip:].T.astype(float), dt


def test_welch_psd_matches_iso_8608_at_speed(long_run):
    X, dt = long_run
    Gq, v, n0, f0, intensity = 256e-6, 15.0, 0.1, 0.011 * 15.0, 0.5
    P = []
    for g in range(0, X.shape[0], 16):  # in groups, to keep the segment FFTs small
        f, Pg = ss.welch(X[g : g + 16], fs=1 / dt, nperseg=8192, axis=-1)
        P.append(Pg)
    P = np.concatenate(P).mean(axis=0)
    band = (f >= 0.5) & (f <= 10.0)
    f, P = f[band], P[band]
    # ISO 8608: Gd(n) = Gd(n0) (n/n0)^-2 (one-sided, m^3); at speed v, G(f) = Gd(f/v) / v.
    # The block's one-sided PSD is 2 intensity x that, i.e. exactly ISO for intensity = 1/2.
    iso = 2 * intensity * (Gq * (f / v / n0) ** -2) / v
    # the exact OU spectrum adds the low-frequency corner f0 (10 % below ISO at 0.5 Hz)
    ou = 2 * intensity * Gq * n0**2 * v / (f**2 + f0**2)
    assert np.max(np.abs(P / ou - 1)) < 0.10  # every Welch bin, 0.5 .. 10 Hz
    assert abs(np.mean(P / ou - 1)) < 0.01  # no overall scale error
    hi = f >= 2.0  # where the corner is below 0.7 %: the ISO line itself
    assert np.max(np.abs(P[hi] / iso[hi] - 1)) < 0.10


def test_variance_matches_the_ou_formula(long_run):
    X, _ = long_run
    # q' = -a q + b xi: variance b^2 / (2 a) = pi intensity Gq n0^2 v / f0
    var = math.pi * 0.5 * 256e-6 * 0.1**2 * 15.0 / (0.011 * 15.0)
    assert np.mean(X**2) == pytest.approx(var, rel=0.03)
    assert abs(np.mean(X)) < 0.03 * math.sqrt(var)


# -- through the runner ---------------------------------------------------------------------
def road_diagram(params, t_end=2.0, dt=1e-3, seed=1):
    return {
        "name": "road",
        "sim": {"t_end": t_end, "dt": dt, "seed": seed},
        "blocks": {"road": {"type": "iso8608_road", "params": params}},
    }


def test_seeding_through_the_runner():
    base = simulate(road_diagram({"seed": 5}))["road.zr"][:, 0]
    assert np.array_equal(base, simulate(road_diagram({"seed": 5}))["road.zr"][:, 0])
    assert np.array_equal(base, simulate(road_diagram({"seed": 5}, seed=99))["road.zr"][:, 0])
    other = simulate(road_diagram({"seed": 6}))["road.zr"][:, 0]
    assert not np.allclose(base[1:], other[1:])
    # without its own seed the road follows the run's seed
    a = simulate(road_diagram({}, seed=1))["road.zr"][:, 0]
    b = simulate(road_diagram({}, seed=2))["road.zr"][:, 0]
    assert np.array_equal(a, simulate(road_diagram({}, seed=1))["road.zr"][:, 0])
    assert not np.allclose(a[1:], b[1:])


def test_runner_draws_one_fresh_normal_per_step():
    """zr[k+1] - phi zr[k] = sigma_d w[k]: the recovered draws are iid standard normal."""
    dt = 1e-3
    res = simulate(road_diagram({"road_class": "B", "seed": 11}, t_end=60.0, dt=dt))
    assert res.status == "ok"
    zr = res["road.zr"][:, 0]
    assert zr[0] == 0.0
    a, b = road_ou(64e-6)
    phi, qd = van_loan(a, b, dt)
    w = (zr[1:] - phi * zr[:-1]) / math.sqrt(qd)
    n = len(w)
    assert abs(w.mean()) < 5 / math.sqrt(n)
    assert w.std() == pytest.approx(1.0, abs=5 * math.sqrt(0.5 / n))
    assert abs(np.corrcoef(w[1:], w[:-1])[0, 1]) < 5 / math.sqrt(n)
