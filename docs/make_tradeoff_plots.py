"""Plots and numbers of docs/tradeoff.md: the LQR front (Hrovat curve) and the transmissibility.

Run from the repository root::

    .venv/bin/python docs/make_tradeoff_plots.py [--out docs/img]

Writes ``tradeoff_lqr_front.png`` and ``transmissibility_passive.png`` and prints the numbers
the page quotes. Everything comes from blocks/suspension_lqr.py (Lyapunov and Riccati equations
on the linear quarter car with the ``iso8608_road`` block's default road: Gq = 512e-6 m^3,
54 km/h, intensity 0.5); no simulation.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from blocks.suspension_lqr import (
    closed_loop_rms,
    closed_loop_ss,
    hrovat_front,
    lqr_gain,
    lqr_wk,
    passive_rms,
    passive_transmissibility,
    transmissibility,
)

TYRE_WEIGHTS = (0.0, 1.0)
EXAMPLE = (1.0, 1.0)  # (w_defl, w_tyre) of the LQR car drawn on the transmissibility plot


def wk_front(w_defl=None, r_force=1e-2) -> dict:
    """The LQR on the Wk-weighted acceleration (tyre weight 0) over the deflection weight."""
    w_defl = np.logspace(-3, 3, 61) if w_defl is None else np.asarray(w_defl, dtype=float)
    rows = [lqr_wk(float(w), 0.0, r_force)[2] for w in w_defl]
    return {k: np.array([r[k] for r in rows]) for k in rows[0]} | {"w_defl": w_defl, "r_force": r_force}


def front_figure(fronts, wk, passive, path: Path) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    pairs = (
        ("rms_defl", 1e3, "RMS suspension deflection (mm)"),
        ("rms_tyre", 1.0, "RMS dynamic tyre force (N)"),
    )
    for ax, (key, scale, label) in zip(axes[:2], pairs):
        for wt, fr in fronts.items():
            ax.plot(fr[key] * scale, fr["rms_acc"], "-", label=f"LQR front, tyre weight {wt:g}")
        ax.plot(passive[key] * scale, passive["rms_acc"], "ks", ms=8, label="passive")
        ax.set_xlabel(label)
        ax.set_ylabel("RMS body acceleration (m/s$^2$)")
        ax.grid(True, alpha=0.3)
    ax = axes[2]
    for wt, fr in fronts.items():
        ax.plot(fr["rms_defl"] * 1e3, fr["rms_acc_wk"], "-", label=f"LQR front, tyre weight {wt:g}")
    ax.plot(
        wk["rms_defl"] * 1e3,
        wk["rms_acc_wk"],
        "C2-.",
        label=f"LQR on a$_w$ (Wk), tyre weight 0, force weight {wk['r_force']:g}",
    )
    ax.plot(passive["rms_defl"] * 1e3, passive["rms_acc_wk"], "ks", ms=8, label="passive")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("RMS suspension deflection (mm)")
    ax.set_ylabel("ISO 2631-1 a$_w$ (Wk-weighted RMS, m/s$^2$)")
    ax.grid(True, alpha=0.3)
    for ax in axes:
        ax.set_ylim(0, 2.2 * passive["rms_acc"])
        ax.text(
            0.98,
            0.02,
            "to be added: fixed alpha and adaptive points\nfrom `blockrun study`",
            transform=ax.transAxes,
            ha="right",
            va="bottom",
            fontsize=8,
            color="0.4",
        )
    axes[0].set_xlim(0, 3 * passive["rms_defl"] * 1e3)
    axes[1].set_xlim(0, 3 * passive["rms_tyre"])
    axes[2].set_xlim(0, 3 * passive["rms_defl"] * 1e3)
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle(
        "Full-state LQR on the linear quarter car, ISO 8608 road (Gq 512e-6 m$^3$, 54 km/h): "
        "stationary RMS from the Lyapunov equation"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def transmissibility_figure(path: Path) -> dict:
    f = np.logspace(-1, np.log10(50.0), 600)
    passive = passive_transmissibility(f)
    K, _, _ = lqr_gain(*EXAMPLE)
    lqr = transmissibility(*closed_loop_ss(K), f)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    panels = (
        ("zs_ddot", "body acceleration / road height (1/s$^2$)"),
        ("deflection", "deflection / road height (-)"),
        ("tire_force", "dynamic tyre force / road height (N/m)"),
    )
    for ax, (key, label) in zip(axes, panels):
        ax.loglog(f, passive[key], "k-", label="passive")
        ax.loglog(f, lqr[key], "C0--", label=f"LQR, w_defl {EXAMPLE[0]:g}, w_tyre {EXAMPLE[1]:g}")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        ax.text(
            0.02,
            0.02,
            "to be added: fixed alpha = 0 and 1\n(`blockrun linearize`)",
            transform=ax.transAxes,
            ha="left",
            va="bottom",
            fontsize=8,
            color="0.4",
        )
    axes[0].legend(loc="upper left", fontsize=8)
    fig.suptitle("Transmissibility from road height zr (Bode magnitude, python-control)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    i_body = np.argmax(passive["zs"])
    return {"f_peak_zs": float(f[i_body]), "peak_zs": float(passive["zs"][i_body])}


def report(fronts, wk, passive, trans) -> None:
    print("passive:", ", ".join(f"{k} = {v:.4g}" for k, v in passive.items()))
    for wt, fr in fronts.items():
        print(f"LQR front, tyre weight {wt:g}: w_defl {fr['w_defl'][0]:g} .. {fr['w_defl'][-1]:g}")
        print(
            f"  rms_acc {fr['rms_acc'].min():.4g} .. {fr['rms_acc'].max():.4g} m/s^2, "
            f"rms_defl {fr['rms_defl'].min() * 1e3:.3g} .. {fr['rms_defl'].max() * 1e3:.3g} mm, "
            f"rms_tyre {fr['rms_tyre'].min():.4g} .. {fr['rms_tyre'].max():.4g} N, "
            f"rms_acc_wk {fr['rms_acc_wk'].min():.4g} .. {fr['rms_acc_wk'].max():.4g} m/s^2"
        )
        order = np.argsort(fr["rms_defl"])
        d = fr["rms_defl"][order]
        if not d[0] <= passive["rms_defl"] <= d[-1]:
            print(
                f"  the front does not reach the passive deflection ({d[-1] * 1e3:.3g} mm at the lowest weight)"
            )
            continue
        acc = np.interp(passive["rms_defl"], d, fr["rms_acc"][order])
        tyre = np.interp(passive["rms_defl"], d, fr["rms_tyre"][order])
        print(
            f"  at the passive deflection: rms_acc {acc:.4g} m/s^2 ({acc / passive['rms_acc'] - 1:+.1%}), "
            f"rms_tyre {tyre:.4g} N ({tyre / passive['rms_tyre'] - 1:+.1%})"
        )
    order = np.argsort(wk["rms_defl"])
    aw = np.interp(passive["rms_defl"], wk["rms_defl"][order], wk["rms_acc_wk"][order])
    print(
        f"LQR on a_w (force weight {wk['r_force']:g}): rms_acc_wk {wk['rms_acc_wk'].min():.4g} .. "
        f"{wk['rms_acc_wk'].max():.4g}; at the passive deflection a_w {aw:.4g} m/s^2 "
        f"({aw / passive['rms_acc_wk'] - 1:+.1%})"
    )
    K, _, _ = lqr_gain(*EXAMPLE)
    ex = closed_loop_rms(K)
    print(
        f"example LQR (w_defl {EXAMPLE[0]:g}, w_tyre {EXAMPLE[1]:g}): "
        + ", ".join(f"{k} = {v:.4g} ({v / passive[k] - 1:+.1%})" for k, v in ex.items())
    )
    print(f"passive body transmissibility peak {trans['peak_zs']:.3g} at {trans['f_peak_zs']:.3g} Hz")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/img", help="folder for the PNGs (default docs/img)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    passive = passive_rms()
    fronts = {wt: hrovat_front(np.logspace(-4, 3, 99), w_tyre=wt) for wt in TYRE_WEIGHTS}
    wk = wk_front()
    front_figure(fronts, wk, passive, out / "tradeoff_lqr_front.png")
    trans = transmissibility_figure(out / "transmissibility_passive.png")
    report(fronts, wk, passive, trans)
    print(f"wrote {out / 'tradeoff_lqr_front.png'} and {out / 'transmissibility_passive.png'}")


if __name__ == "__main__":
    main()
