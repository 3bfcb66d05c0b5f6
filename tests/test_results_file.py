"""results.npz: what Results.save writes comes back bit for bit, stays a plain .npz, deflates only
the held signals and the axes, and files of the earlier format still load."""

from __future__ import annotations

import json
import zipfile

import numpy as np

from runner.api import load, simulate
from runner.jsonutil import json_default
from runner.results import Results

T = 2001


def bits(a: np.ndarray) -> np.ndarray:
    """The array's bytes as unsigned integers: equal bits, NaN payloads and -0.0 included."""
    a = np.ascontiguousarray(a)
    return a.view(f"u{a.dtype.itemsize}")


def made_by_hand() -> Results:
    rng = np.random.default_rng(17)
    noise = rng.standard_normal((T, 3))
    held = np.repeat(rng.standard_normal((-(-T // 10), 3)), 10, axis=0)[:T]  # a 10x slower block
    odd = noise[:, :1].copy()
    odd[::7] = -0.0
    odd[5::11] = np.nan
    odd[6] = np.inf
    odd[9] = np.frombuffer(np.uint64(0x7FF8_0000_DEAD_BEEF).tobytes(), dtype=float)[0]  # a NaN payload
    stopped = noise[:, :1].copy()
    stopped[1500:] = np.nan  # a diverged scenario's tail
    return Results(
        name="by_hand",
        t=np.arange(T) * 1e-3,
        signals={
            "a.noise": noise,
            "a.held": held,
            "a.const": np.full((T, 3), 2.5),
            "a.odd": odd,
            "a.stopped": stopped,
            "a.vector": rng.standard_normal((T, 3, 4)),  # (T, B, N)
            "a.held_vector": np.repeat(rng.standard_normal((T // 20 + 1, 3, 2)), 20, axis=0)[:T],
        },
        variants=[{"k": 1.0}, {"k": 2.0}, {"k": 3.0}],
        seeds=[1, 2, 3],
        dt=1e-3,
        steps=np.arange(T),
        status="diverged",
        message="a.stopped is NaN at t = 1.5 s",
        stop_time=1.5,
        stop_block="a",
        stop_port="stopped",
        aliases={"sub.out": "a.held"},
        meta={"backend": "python"},
        variant_status=[{"status": "ok"}, {"status": "diverged", "time": 1.5}, {"status": "ok"}],
    )


def same(a: Results, b: Results) -> None:
    assert list(a.signals) == list(b.signals)
    for k, v in a.signals.items():
        assert b.signals[k].dtype == v.dtype and b.signals[k].shape == v.shape, k
        assert np.array_equal(bits(b.signals[k]), bits(v)), k
    assert np.array_equal(bits(a.t), bits(b.t)) and np.array_equal(a.steps, b.steps)
    for f in ("name", "status", "message", "variants", "seeds", "dt", "stop_time", "stop_block", "stop_port"):
        assert getattr(a, f) == getattr(b, f), f
    assert a.aliases == b.aliases and a.meta == b.meta and a.variant_status == b.variant_status
    assert np.array_equal(b["sub.out"], a["a.held"])


def test_round_trip_is_bit_for_bit(tmp_path):
    res = made_by_hand()
    same(res, Results.load(res.save(tmp_path)))


def test_the_file_is_a_plain_npz_with_only_held_members_deflated(tmp_path):
    res = made_by_hand()
    path = res.save(tmp_path)
    with np.load(path) as z:  # any numpy reads every signal under its public name
        assert set(z.files) == {"t", "step", "__info__", *res.signals}
        for k, v in res.signals.items():
            assert np.array_equal(bits(z[k]), bits(v))
    with zipfile.ZipFile(path) as zf:
        deflated = {
            i.filename[: -len(".npy")] for i in zf.infolist() if i.compress_type == zipfile.ZIP_DEFLATED
        }
    # held: changes at fewer than one row in 4; "a.odd" changes at most rows (-0.0, NaN, noise)
    assert deflated == {"t", "step", "a.held", "a.const", "a.held_vector"}
    plain = tmp_path / "plain.npz"
    np.savez(plain, t=res.t, step=res.steps, **res.signals)
    held_bytes = sum(res.signals[k].nbytes for k in ("a.held", "a.const", "a.held_vector"))
    assert path.stat().st_size < plain.stat().st_size - 0.7 * held_bytes


def test_a_file_of_the_earlier_format_still_loads(tmp_path):
    """The format before the held members were deflated: ``np.savez``, every member stored."""
    res = made_by_hand()
    info = {
        f: getattr(res, f)
        for f in (
            "name",
            "status",
            "message",
            "variants",
            "seeds",
            "dt",
            "stop_time",
            "stop_block",
            "stop_port",
        )
    }
    info.update(meta=res.meta, aliases=res.aliases, variant_status=res.variant_status)
    old = tmp_path / "results.npz"
    np.savez(
        old,
        t=res.t,
        step=res.steps,
        **res.signals,
        __info__=np.array(json.dumps(info, default=json_default)),
    )
    same(res, Results.load(old))
    # and the oldest, before aliases, meta and variant_status were saved
    for k in ("aliases", "meta", "variant_status"):
        del info[k]
    np.savez(old, t=res.t, step=res.steps, **res.signals, __info__=np.array(json.dumps(info)))
    back = Results.load(old)
    assert back.aliases == {} and back.meta == {} and back.variant_status == []
    for k, v in res.signals.items():
        assert np.array_equal(bits(back.signals[k]), bits(v))


def test_a_runs_results_round_trip(tmp_path):
    """A real run: a discrete (held) signal among continuous ones, a sweep of 2."""
    system = load(
        {
            "name": "mixed",
            "sim": {"t_end": 0.5, "dt": 1e-3},
            "blocks": {
                "s": {"type": "sine", "params": {"frequency_hz": 3.0}},
                "zoh": {"type": "unit_delay", "params": {"sample_time": 0.01}},
                "g": {"type": "gain", "params": {"k": 2.0}},
            },
            "connections": [{"from": "s.y", "to": "zoh.u"}, {"from": "zoh.y", "to": "g.u"}],
            "sweep": {"params": {"g.k": [1.0, 3.0]}},
        }
    )
    res = simulate(system, backend="python")
    path = res.save(tmp_path)
    back = Results.load(path)
    for k, v in res.signals.items():
        assert np.array_equal(bits(back.signals[k]), bits(v)), k
    assert np.array_equal(back.t, res.t) and back.variants == res.variants
    with zipfile.ZipFile(path) as zf:
        kinds = {i.filename: i.compress_type for i in zf.infolist()}
    assert kinds["zoh.y.npy"] == kinds["g.y.npy"] == zipfile.ZIP_DEFLATED  # held for 10 steps
    assert kinds["s.y.npy"] == zipfile.ZIP_STORED
