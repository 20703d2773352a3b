"""The ``siso-zeta-opt`` scenario: Fig. 5.23, eq. (5.98)'s zeta_opt against a brute-force search (section 5.6).

Eq. (5.98) picks zeta_opt(phi) as the maximiser of eq. (5.97)'s decay-rate bound; the text verifies it against
"the true optimal damping ratio ... found by brute-force search using simulation" over phi in [1:1:60] deg and
zeta in [0.1:0.01:1], and finds that eq. (5.98) "seems to be an accurate method". The text does not define the
brute-force criterion. vsdrake reports two (:func:`vsdrake.control.lyapunov.brute_force_zeta_opt`): the
smallest zeta without overshoot, which needs a tolerance (0.1 % of phi: chosen because it agrees with eq. 5.98,
so the run is marked a reconstruction, docs/errata.md L3), and the zeta with the shortest 2 % settling time.

Metrics (``metrics.json``): per phi ``zeta_opt_eq_5_98``, ``zeta_opt_no_overshoot``, ``zeta_opt_settling``;
the largest differences from eq. (5.98); the values at 20 and 60 deg (section 5.4's cases 1 and 2) when those
are on the grid. Files: ``zeta_opt.csv`` (one row per phi), ``zeta_opt.png`` (Fig. 5.23).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vsdrake.config import ConfigError
from vsdrake.control.lyapunov import PRINTED_K2_COEFFICIENT, brute_force_zeta_opt, zeta_opt_estimate
from vsdrake.scenarios.base import Scenario
from vsdrake.scenarios.output import save_figure, write_metrics
from vsdrake.scenarios.plots import styled

__all__ = ["ZetaOptConfig", "ZetaOptRun", "zeta_opt_metrics"]


@dataclass
class ZetaOptConfig:
    """Options of ``siso-zeta-opt``: the grids of Fig. 5.23 and the brute force's criteria.

    ``phi_deg``: initial image angles (deg, each in (0, 76.8], Lemma 2's region); ``zeta_min`` / ``zeta_max`` /
    ``zeta_step``: the damping-ratio grid; ``overshoot_tol_pct``: overshoot (in % of phi) still counted as
    none; ``k2_coefficient``: eq. (5.97)'s 1.71 as printed, or 1.65 (docs/errata.md L2).
    """

    phi_deg: list[float] = field(default_factory=lambda: [float(p) for p in range(1, 61)])
    zeta_min: float = 0.1
    zeta_max: float = 1.0
    zeta_step: float = 0.01
    overshoot_tol_pct: float = 0.1
    duration: float = 8.0
    dt: float = 1e-3
    omega_n: float = 10.0
    k2_coefficient: float = PRINTED_K2_COEFFICIENT

    def __post_init__(self):
        phi = np.asarray(self.phi_deg, float)
        if phi.ndim != 1 or phi.size == 0 or not np.all((phi > 0) & (phi <= 76.8)):
            raise ConfigError(f"phi_deg must be a non-empty list of angles in (0, 76.8] deg; got {self.phi_deg!r}")
        if not (0 < self.zeta_min <= self.zeta_max and self.zeta_step > 0):
            raise ConfigError(
                f"need 0 < zeta_min <= zeta_max and zeta_step > 0; got {self.zeta_min}, {self.zeta_max}, "
                f"{self.zeta_step}"
            )
        if (self.zeta_max - self.zeta_min) / self.zeta_step > 10_000:
            raise ConfigError(f"the zeta grid has more than 10 000 values; raise zeta_step (got {self.zeta_step})")
        if not 0 <= self.overshoot_tol_pct <= 100:
            raise ConfigError(f"overshoot_tol_pct must be in [0, 100] %; got {self.overshoot_tol_pct}")
        if not (0 < self.dt < self.duration):
            raise ConfigError(f"need 0 < dt < duration; got dt = {self.dt}, duration = {self.duration}")
        if self.k2_coefficient <= 0:
            raise ConfigError(f"k2_coefficient must be > 0 (1.71 printed, 1.65 = 2 x 0.825); got {self.k2_coefficient}")

    @property
    def zeta_grid(self) -> np.ndarray:
        n = int(round((self.zeta_max - self.zeta_min) / self.zeta_step))
        return np.round(self.zeta_min + self.zeta_step * np.arange(n + 1), 10)


def zeta_opt_metrics(config: ZetaOptConfig) -> dict:
    """Fig. 5.23's numbers for ``config``: eq. (5.98) and the two brute-force criteria, per phi."""
    phi = np.radians(np.asarray(config.phi_deg, float))
    bf = brute_force_zeta_opt(
        phi,
        config.zeta_grid,
        omega_n=config.omega_n,
        duration=config.duration,
        dt=config.dt,
        overshoot_tol_pct=config.overshoot_tol_pct,
    )
    est = zeta_opt_estimate(phi, omega_n=config.omega_n, k2_coefficient=config.k2_coefficient)
    d_noos = bf.zeta_opt_no_overshoot - est
    d_settle = bf.zeta_opt_settling - est
    metrics = {
        "phi_deg": [float(p) for p in config.phi_deg],
        "zeta_opt_eq_5_98": est.tolist(),
        "zeta_opt_no_overshoot": bf.zeta_opt_no_overshoot.tolist(),
        "zeta_opt_settling": bf.zeta_opt_settling.tolist(),
        "max_abs_difference_no_overshoot": float(np.nanmax(np.abs(d_noos))),
        "max_abs_difference_settling": float(np.max(np.abs(d_settle))),
        "overshoot_tol_pct": config.overshoot_tol_pct,
        "zeta_grid": [float(config.zeta_min), float(config.zeta_max), float(config.zeta_step)],
    }
    for p in (20.0, 60.0):
        if p in config.phi_deg:
            i = list(config.phi_deg).index(p)
            for key in ("zeta_opt_eq_5_98", "zeta_opt_no_overshoot", "zeta_opt_settling"):
                metrics[f"{key}_at_{p:g}deg"] = metrics[key][i]
    return metrics


@styled
def _figure(metrics: dict):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    phi = metrics["phi_deg"]
    ax.plot(phi, metrics["zeta_opt_eq_5_98"], "-", label="eq. (5.98)")
    ax.plot(
        phi,
        metrics["zeta_opt_no_overshoot"],
        "o",
        ms=3,
        label=f"brute force: smallest zeta with overshoot <= {metrics['overshoot_tol_pct']:g} %",
    )
    ax.plot(phi, metrics["zeta_opt_settling"], "s", ms=3, label="brute force: shortest 2 % settling")
    ax.set(xlabel="initial image angle phi (deg)", ylabel="zeta_opt", title="Fig. 5.23: zeta_opt against eq. (5.98)")
    ax.legend(fontsize=8)
    return fig


class ZetaOptRun(Scenario):
    """The ``zeta-opt`` kind: Fig. 5.23 (:class:`ZetaOptConfig`)."""

    Config = ZetaOptConfig
    visualises = False

    def run(self, config=None, *, out=None, meshcat=None):
        if meshcat is not None:
            raise ConfigError(f"{self.name} has no Meshcat visualisation (a study of the reduced loop); drop --meshcat")
        config = self.configure() if config is None else config
        t0 = time.perf_counter()
        metrics = {"scenario": self.name, **zeta_opt_metrics(config), **self.provenance(config)}
        metrics["dissertation_claims"] = self.dissertation
        metrics["wall_time_s"] = time.perf_counter() - t0
        if out is not None:
            out = Path(out)
            out.mkdir(parents=True, exist_ok=True)
            write_metrics(out, metrics)
            rows = np.column_stack(
                [
                    metrics["phi_deg"],
                    metrics["zeta_opt_eq_5_98"],
                    metrics["zeta_opt_no_overshoot"],
                    metrics["zeta_opt_settling"],
                ]
            )
            np.savetxt(
                out / "zeta_opt.csv",
                rows,
                delimiter=",",
                header="phi_deg,zeta_opt_eq_5_98,zeta_opt_no_overshoot,zeta_opt_settling",
                comments="",
                fmt="%.10g",
            )
            save_figure(out, _figure(metrics), "zeta_opt.png")
        return self.result(config, metrics, {}, out)
