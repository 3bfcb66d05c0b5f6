"""Issue 9 through the command line: the limit stop, --no-limits, the manifest and the overrides,
--max-input, the help texts, the quiet pipes and ``blockrun view`` (the faults: test_run_faults.py)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from runner.cli import main
from runner.outdir import verify

ROOT = Path(__file__).resolve().parents[1]
BLOCKRUN = Path(sys.executable).with_name("blockrun")


def _ramp(tmp: Path, limits: dict | None = None, name: str = "ramp") -> Path:
    """y = t (an integrator of 1), 1 s at dt = 1 ms; ``limits:`` as given."""
    d = {
        "name": name,
        "sim": {"t_end": 1.0, "dt": 1e-3},
        "blocks": {"one": {"type": "constant", "params": {"value": 1.0}}, "x": {"type": "integrator"}},
        "connections": [{"from": "one.y", "to": "x.u"}],
    }
    if limits is not None:
        d["limits"] = limits
    p = tmp / f"{name}.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


def test_a_limit_stops_the_run_with_one_line_and_keeps_the_data(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main([str(_ramp(tmp_path, {"x.y": [-1.0, 0.2505]})), "--out", str(out), "--no-rerun", "-q"])
    err = capsys.readouterr().err
    assert rc == 1 and len(err.splitlines()) == 1, err
    # y = t crosses 0.2505 first at the sample t = 0.251 (row 251): independent of the code
    for part in ("x.y", "0.2505", "t = 0.251 s", "block x", "limits: x.y", "--no-limits"):
        assert part in err, (part, err)
    with np.load(out / "results.npz") as z:
        info = json.loads(str(z["__info__"]))
        assert info["status"] == "limit" and z["t"].shape == (252,)  # kept up to the crossing
        np.testing.assert_allclose(z["x.y"][:, 0], z["t"], atol=1e-12)
    assert json.loads((out / "manifest.json").read_text())["status"] == "limit"
    assert verify(out) == []


def test_no_limits_runs_through(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(
        [str(_ramp(tmp_path, {"x.y": [-1.0, 0.2505]})), "--out", str(out), "--no-rerun", "-q", "--no-limits"]
    )
    assert rc == 0, capsys.readouterr().err
    with np.load(out / "results.npz") as z:
        assert z["t"].shape == (1001,) and abs(z["x.y"][-1, 0] - 1.0) < 1e-9


def test_a_limits_glob_matching_no_signal_is_bad_input(tmp_path, capsys):
    rc = main(["validate", str(_ramp(tmp_path, {"nosuch.*": [0, 1]}))])
    err = capsys.readouterr().err
    assert rc == 2 and "limits.nosuch.*" in err and "matches no signal" in err and len(err.splitlines()) == 1


def test_travel_limit_stops_a_quarter_car_and_metrics_json_says_so(tmp_path):
    """fig9 for 1.5 s with a 1 cm travel bound: the bump road's first deflections pass 1 cm."""
    out = tmp_path / "out"
    r = subprocess.run(
        [str(BLOCKRUN), str(ROOT / "diagrams/fig9.yaml"), "--t-end", "1.5", "--out", str(out), "--no-rerun",
         "--no-plots", "-q", "--set", "car.travel_limit=0.01"],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode == 1 and len(r.stderr.splitlines()) == 1, r.stderr
    assert "car.deflection" in r.stderr and "block car" in r.stderr and "0.01 m" in r.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "limit" and "car.deflection" in metrics["message"]
    with np.load(out / "results.npz") as z:
        d = np.abs(z["car.deflection"][:, 0])
        assert d[-1] > 0.01 and np.all(d[:-1] <= 0.01)  # stopped at the first sample past it
        info = json.loads(str(z["__info__"]))
        assert info["meta"]["overrides"] == {"car.travel_limit": 0.01}
    man = json.loads((out / "manifest.json").read_text())
    assert man["overrides"] == {"car.travel_limit": 0.01} and set(man["files"]) == {
        "results.npz",
        "metrics.json",
    }


def test_the_default_name_must_stay_inside_out(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = _ramp(tmp_path)
    p.write_text(p.read_text().replace("name: ramp", "name: ../../escape"))
    rc = main([str(p), "--no-rerun", "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and "name" in err and len(err.splitlines()) == 1
    assert not (tmp_path.parent / "escape").exists() and not (tmp_path / "out").exists()


def test_out_that_is_a_file_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    import runner.engine as engine

    monkeypatch.setattr(engine, "run", lambda *a, **k: pytest.fail("the run started"))
    (tmp_path / "afile").write_text("x")
    rc = main([str(_ramp(tmp_path)), "--out", str(tmp_path / "afile"), "--no-rerun", "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.splitlines()) == 1 and "afile" in err


def test_max_input_raises_the_file_size_limit(tmp_path, capsys):
    p = _ramp(tmp_path)
    p.write_text(p.read_text() + "# " + "x" * (2 * 1024 * 1024) + "\n")  # a 2 MiB comment
    assert main(["validate", str(p), "--max-input", "1"]) == 2
    err = capsys.readouterr().err
    assert "MiB" in err and "--max-input" in err or "limit" in err, err
    assert main(["validate", str(p)]) == 0  # below the default 16 MiB


def test_set_without_a_dot_is_bad_input_in_our_words(tmp_path, capsys):
    rc = main(["validate", str(_ramp(tmp_path)), "--set", "g=1"])
    err = capsys.readouterr().err
    assert rc == 2 and "no dot" in err and len(err.splitlines()) == 1


def test_top_level_help_shows_the_run_options(capsys):
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    for opt in ("--set", "--t-end", "--out", "--no-rerun", "--serve", "--quiet", "--no-limits", "view"):
        assert opt in text, opt


def test_blocks_listing_marks_the_tuned_preset_values(capsys):
    assert main(["blocks"]) == 0
    text = capsys.readouterr().out
    preset = yaml.safe_load((ROOT / "diagrams/subsystems/adaptive_adrc.yaml").read_text())
    w = preset["blocks"]["eso"]["params"]["w"]
    thr = preset["blocks"]["env"]["params"]["threshold"]
    assert f"(tuned preset: {w!r})" in text and f"(tuned preset: {thr!r})" in text


@pytest.mark.parametrize("cmd", [["blocks"], ["graph", str(ROOT / "diagrams/fig9.yaml"), "--code"]])
def test_the_real_command_into_head_is_quiet(cmd):
    for _ in range(3):
        p = subprocess.Popen([str(BLOCKRUN), *cmd], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        p.stdout.readline()
        p.stdout.close()  # as `| head -1` does
        err = p.stderr.read().decode()
        p.wait(timeout=120)
        p.stderr.close()
        assert "Traceback" not in err and "BrokenPipe" not in err, err


def test_view_is_a_subcommand_and_refuses_a_missing_file(tmp_path):
    r = subprocess.run(
        [str(BLOCKRUN), "view", str(tmp_path / "nope.rrd"), "--web"], capture_output=True, text=True
    )
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1 and "nope.rrd" in r.stderr, r.stderr


def test_serve_prints_its_address_before_the_run_ends(tmp_path):
    """--serve: the address is on stderr while the run is still going (results.npz not yet there)."""
    d = yaml.safe_load(_ramp(tmp_path).read_text())
    d["sim"]["t_end"] = 2000.0  # 2 million steps: many seconds
    p = tmp_path / "long.yaml"
    p.write_text(yaml.safe_dump(d))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [str(BLOCKRUN), str(p), "--out", str(out), "--serve", "-q"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 90
        line = ""
        while time.monotonic() < deadline and not line.startswith("web viewer: "):
            line = proc.stderr.readline()
            if not line and proc.poll() is not None:
                break
        assert line.startswith("web viewer: http://127.0.0.1:"), line
        assert proc.poll() is None and not (out / "results.npz").exists()  # still running
        time.sleep(2.0)  # into the loop (a Ctrl-C while the recording is still being set up saves nothing)
        proc.send_signal(signal.SIGINT)  # stop the run: it saves, then keeps serving
        while time.monotonic() < deadline and "serving the web viewer" not in line:
            line = proc.stderr.readline()
            if not line and proc.poll() is not None:
                break
        proc.send_signal(signal.SIGINT)  # stop the server (blockrun stops its own rerun child)
        assert proc.wait(timeout=60) == 1
        assert verify(out) == [] and (out / "results.npz").is_file()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
        proc.stdout.close()
        proc.stderr.close()


def _bump_diagram(windows: dict) -> dict:
    """A passive and a driven quarter car on two bumps (t1 = 0.2 s and 0.6 s, 3 m at 15 m/s)."""
    return {
        "name": "bw",
        "sim": {"t_end": 1.2, "dt": 1e-3},
        "blocks": {
            "road": {
                "type": "bump_road",
                "params": {"bumps": [0.2, {"t1": 0.6, "length": 3.0}], "length": 1.5, "v": 15.0},
            },
            "passive": {"type": "quarter_car"},
            "car": {"type": "quarter_car"},
            "u0": {"type": "constant", "params": {"value": 0.0}},
            "a": {"type": "clock"},
        },
        "connections": [
            {"from": "road.zr", "to": "passive.zr"},
            {"from": "road.zr", "to": "car.zr"},
            {"from": "u0.y", "to": "passive.u"},
            {"from": "u0.y", "to": "car.u"},
        ],
        "metrics": {"baseline": "passive", "cars": ["car"], "alpha": "a.t", "windows": windows},
    }


def test_metric_windows_named_by_the_bumps_follow_them():
    from blocks.quarter_car_report import compute_metrics
    from runner.diagram import load
    from runner.engine import compile_system, run

    system = load(_bump_diagram({"b": "bumps", "pre": "before_bumps", "post": "after_bumps"}))
    res = run(compile_system(system))
    m = compute_metrics(system, res)
    w = m["variants"][0]["alpha"]["windows"]
    # alpha = t here, so a window's mean is the mean of the sample times in it: bumps from
    # t1 = 0.2 s to 0.6 + 3 / 15 = 0.8 s; before [0, 0.2]; after [0.8, 1.2]
    t = res.t
    for name, (lo, hi) in {"b": (0.2, 0.8), "pre": (0.0, 0.2), "post": (0.8, 1.2)}.items():
        sel = t[(t >= lo - 1e-12) & (t <= hi + 1e-12)]
        assert abs(w[name] - sel.mean()) < 1e-9, (name, w[name], sel.mean())
    assert not any("does not match" in n for n in m["notes"])


def test_a_numeric_bumps_window_off_the_bumps_gets_a_note():
    from blocks.quarter_car_report import compute_metrics
    from runner.diagram import load
    from runner.engine import compile_system, run

    system = load(_bump_diagram({"bumps": [0.3, 0.8]}))
    m = compute_metrics(system, run(compile_system(system)))
    assert any("window bumps [0.3, 0.8] does not match the bumps (0.2 .. 0.8 s)" in n for n in m["notes"]), m[
        "notes"
    ]
    system = load(_bump_diagram({"bumps": [0.2, 0.8]}))
    m = compute_metrics(system, run(compile_system(system)))
    assert not any("does not match" in n for n in m["notes"])
