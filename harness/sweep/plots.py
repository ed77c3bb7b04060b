"""Figures of a sweep: late errors against the Γ/μ bound, pressure range against the
model's band, and the coefficients ranked by their influence on the error."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ..plots import save_figure  # noqa: E402
from .store import JOINTS  # noqa: E402

__all__ = ["FIGURES", "plot_late_errors", "plot_pressure_range", "plot_sensitivity", "save_sweep_figures"]

FIGURES = ("late_error_hist.png", "pressure_range.png", "sensitivity.png")




def _bins(n: int) -> int:
    return max(5, min(40, int(round(n**0.5)) * 2))


def plot_late_errors(rows: list[dict], bound: list[float], title: str, path: Path) -> Path:
    """Histogram of each joint's late error (t ≥ transient) with the predicted bound."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, joint, b in zip(axes, JOINTS, bound):
        v = [r[f"late_error_{joint}_rad"] for r in rows]
        ax.hist(v, bins=_bins(len(v)), color="C0", alpha=0.8)
        ax.axvline(b, color="C3", ls="--", lw=1.5, label=f"bound Γ/μ = {b:g} rad")
        ax.set_xlabel(f"{joint}: max |θ̃| after the transient [rad]")
        ax.set_ylabel("samples")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(title)
    return save_figure(fig, path)


def plot_pressure_range(rows: list[dict], band: list[float], title: str, path: Path) -> Path:
    """Histograms of each sample's lowest and highest muscle pressure, and the valid band."""
    fig, ax = plt.subplots(figsize=(8, 3.8))
    lo = [r["pressure_min_kPa"] for r in rows]
    hi = [r["pressure_max_kPa"] for r in rows]
    ax.axvspan(band[0], band[1], color="C2", alpha=0.12, label=f"valid band {band[0]:g}–{band[1]:g} kPa")
    ax.hist(lo, bins=_bins(len(lo)), color="C0", alpha=0.75, label="lowest pressure of a sample")
    ax.hist(hi, bins=_bins(len(hi)), color="C1", alpha=0.75, label="highest pressure of a sample")
    for x in band:
        ax.axvline(x, color="C2", lw=1.2)
    ax.set_xlabel("pressure [kPa]")
    ax.set_ylabel("samples")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return save_figure(fig, path)


def plot_sensitivity(sensitivity: dict, title: str, path: Path) -> Path:
    """Spearman ρ of each coefficient with each joint's late error, ranked by |ρ|."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 5.2))
    for ax, joint in zip(axes, JOINTS):
        ranked = [d for d in sensitivity[joint] if d["rho"] is not None][::-1]
        names = [d["coefficient"] for d in ranked]
        rho = [d["rho"] for d in ranked]
        ax.barh(names, rho, color=["C3" if v > 0 else "C0" for v in rho])
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlim(-1, 1)
        ax.set_xlabel(f"Spearman ρ with the {joint} late error")
        ax.grid(alpha=0.3, axis="x")
        ax.tick_params(axis="y", labelsize=8)
    fig.suptitle(f"{title} (n = {sensitivity['n']})")
    return save_figure(fig, path)


def save_sweep_figures(rows: list[dict], summary: dict, out: Path) -> list[Path]:
    """The three figures of FIGURES into ``out`` from the completed rows."""
    out = Path(out)
    s = summary["sweep"]
    spread = ", ".join(f"{100 * v:g}" for v in s.get("spreads") or [s["spread"]])
    title = f"{len(rows)} plants, ±{spread} %, seed {s['seed']}, {', '.join(s['paths'])}, {s['engine']}"
    paths = [
        plot_late_errors(rows, summary["error_bound_rad"], title, out / FIGURES[0]),
        plot_pressure_range(rows, summary["pressure_band_kPa"], title, out / FIGURES[1]),
    ]
    if summary.get("sensitivity"):
        paths.append(plot_sensitivity(summary["sensitivity"], title, out / FIGURES[2]))
    return paths
