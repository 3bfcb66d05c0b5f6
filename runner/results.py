"""What a run returns: the time base and one array per recorded signal (batch axis always present)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .jsonutil import json_default


@dataclass
class Results:
    """``t`` of shape (T,); ``signals[name]`` of shape (T, B) or (T, B, N).

    Signals are stored under their public names (a subsystem output's, ``ctrl.alpha``; else
    ``block.port``); ``aliases`` maps every other name (``ctrl.alpha_sw.y``) to the stored one, so
    lookups by either work without a second copy of the array.

    ``status`` is ``"ok"``, ``"diverged"``, ``"failed"`` or ``"interrupted"``; on anything but
    ``"ok"`` the arrays hold what was recorded up to the stop and ``message`` says where and why.
    """

    name: str
    t: np.ndarray
    signals: dict[str, np.ndarray]
    variants: list[dict[str, Any]]
    seeds: list[int]
    dt: float
    steps: np.ndarray  # the runner step index of each row
    status: str = "ok"
    message: str = ""
    stop_time: float | None = None
    stop_block: str | None = None
    stop_port: str | None = None
    wall_time: float = 0.0
    n_steps: int = 0
    aliases: dict[str, str] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    variant_status: list[dict[str, Any]] = field(default_factory=list)

    def _resolve(self, key: str) -> str:
        return self.aliases.get(key, key)

    def __getitem__(self, key: str) -> np.ndarray:
        key = self._resolve(key)
        try:
            return self.signals[key]
        except KeyError:
            import difflib

            close = difflib.get_close_matches(key, list(self.signals), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise KeyError(f"no recorded signal {key!r}{hint}") from None

    def __contains__(self, key: str) -> bool:
        return self._resolve(key) in self.signals

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def batch(self) -> int:
        return len(self.variants)

    def variant(self, i: int) -> dict[str, np.ndarray]:
        """Signals of variant ``i`` (batch axis removed)."""
        return {k: v[:, i] for k, v in self.signals.items()}

    def save(self, out_dir: str | Path) -> Path:
        """``<out>/results.npz``: ``t``, ``step`` and one array per signal under its public name."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        path = out / "results.npz"
        info = {
            "name": self.name,
            "status": self.status,
            "message": self.message,
            "variants": self.variants,
            "seeds": self.seeds,
            "dt": self.dt,
            "stop_time": self.stop_time,
            "stop_block": self.stop_block,
            "stop_port": self.stop_port,
            "meta": self.meta,
            "aliases": self.aliases,
            "variant_status": self.variant_status,
        }
        np.savez(
            path,
            t=self.t,
            step=self.steps,
            **self.signals,
            __info__=np.array(json.dumps(info, default=json_default)),
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Results":
        with np.load(path, allow_pickle=False) as z:
            info = json.loads(str(z["__info__"]))
            sig = {k: z[k] for k in z.files if k not in ("t", "step", "__info__")}
            return cls(
                name=info["name"],
                t=z["t"],
                signals=sig,
                variants=info["variants"],
                seeds=info["seeds"],
                dt=info["dt"],
                steps=z["step"],
                status=info["status"],
                message=info["message"],
                stop_time=info["stop_time"],
                stop_block=info["stop_block"],
                stop_port=info["stop_port"],
                aliases=info.get("aliases", {}),
                meta=info.get("meta", {}),
                variant_status=info.get("variant_status", []),
            )
