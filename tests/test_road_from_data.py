"""A road from data: fig7's ISO 8608 road block replaced by ``from_file`` reading the profile that
road produced, saved as CSV and as .npz; the cars and the controller give the same numbers.

The road block is discrete (``sample_time = EVERY_STEP``): its output zr[k] is computed at the
start of step k and held, so every RK4 stage of step k, the one at t_k + dt included, sees zr[k].
A continuous read of the file cannot give that (at t_(k+1) the stage of step k must see zr[k],
the next step's first stage zr[k+1]: two values at one time), so ``from_file`` reads it the way
the road did: ``sample_time: 0`` (once per step, held). Then the plant sees the same numbers and
the runs agree to rounding (in fact exactly); the last test shows the continuous read does not.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from runner.api import simulate

ROOT = Path(__file__).resolve().parents[1]
FIG7 = ROOT / "diagrams" / "fig7.yaml"
T_END = 0.4  # 2000 steps of 0.2 ms: the road has moved by some mm, the controller is active


@pytest.fixture(scope="module")
def original():
    res = simulate(FIG7, t_end=T_END, backend="python")
    assert res.ok, res.message
    return res


def _profile_files(res, folder: Path) -> dict[str, Path]:
    """The road block's output at every step, as CSV (17 significant digits: exact) and .npz."""
    t = np.asarray(res.t, float)
    zr = np.asarray(res["road.zr"][:, 0], float)
    assert len(t) == round(T_END / 2e-4) + 1 and np.all(np.diff(t) > 0)
    csv = folder / "road.csv"
    np.savetxt(csv, np.column_stack([t, zr]), fmt="%.17g", delimiter=",", header="t,zr", comments="")
    npz = folder / "road.npz"
    np.savez(npz, t=t, zr=zr)
    return {"csv": csv, "npz": npz}


def _with_data_road(path: Path, **params) -> dict:
    """fig7 as data, the road block replaced by from_file (same name, same connections)."""
    d = yaml.safe_load(FIG7.read_text(encoding="utf-8"))
    assert d["blocks"]["road"]["type"] == "iso8608_road"
    assert {c["from"] for c in d["connections"] if c["from"].startswith("road.")} == {"road.zr"}
    d["blocks"]["road"] = {
        "type": "from_file",
        "params": {"file": str(path), "columns": ["zr"], "units": {"zr": "m"}, **params},
    }
    d["blocks"]["ctrl"]["file"] = str(FIG7.parent / d["blocks"]["ctrl"]["file"])  # a dict has no folder
    return d


def _assert_same(a, b, tol: float) -> None:
    """Every signal of ``a`` equals ``b``'s to ``tol`` of its largest magnitude."""
    assert set(a.signals) == set(b.signals)
    for name, x in a.signals.items():
        y = b.signals[name]
        scale = float(np.max(np.abs(x))) or 1.0
        err = float(np.max(np.abs(x - y)))
        assert err <= tol * scale, f"{name}: differs by {err:.3g} (scale {scale:.3g})"


@pytest.mark.parametrize("kind", ["csv", "npz"])
@pytest.mark.parametrize("interpolation", ["zoh", "linear"])
def test_the_road_block_replaced_by_its_own_profile_gives_the_same_run(
    original, tmp_path, kind, interpolation
):
    files = _profile_files(original, tmp_path)
    d = _with_data_road(files[kind], interpolation=interpolation, sample_time=0.0, outside="error")
    res = simulate(d, t_end=T_END, backend="python")
    assert res.ok, res.message
    assert np.array_equal(res["road.zr"], original["road.zr"])  # the file gives the road's numbers back
    for sig in ("car.zs_ddot", "car.deflection", "passive.zs_ddot", "ctrl.f", "ctrl.u"):
        assert np.max(np.abs(original[sig])) > 0.0, sig  # the comparison is not of zeros
    _assert_same(original, res, 1e-12)


def test_a_continuous_read_of_the_profile_is_not_what_the_plant_saw(original, tmp_path):
    """Why sample_time: 0: read at each RK4 stage's own time, the stage at t_k + dt of step k
    gets zr[k+1] where the road block held zr[k], so the car moves differently (by far more
    than rounding), with either interpolation."""
    files = _profile_files(original, tmp_path)
    for interpolation in ("zoh", "linear"):
        res = simulate(
            _with_data_road(files["csv"], interpolation=interpolation), t_end=T_END, backend="python"
        )
        assert res.ok, res.message
        x, y = original["car.zs_ddot"], res["car.zs_ddot"]
        assert float(np.max(np.abs(x - y))) > 1e-6 * float(np.max(np.abs(x))), interpolation
