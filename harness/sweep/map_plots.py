"""Figures of a robustness map (:func:`harness.sweep.maps.map_cells`): per path, a heat
map of the fraction within the bound over spread × mass with its 95 % contour and the
paper's ±50 % / 10 kg point, and the late-error quantiles against the spread."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pmarm_models.actuation import JOINTS

from ..plots import save_figure  # noqa: E402
from .maps import QUANTILES  # noqa: E402

__all__ = ["PAPER_POINT", "grid", "plot_heat_map", "plot_quantiles", "save_map_figures"]

PAPER_POINT = (0.5, 10.0)  # (spread, mass [kg]) of the paper's robustness claim




def grid(cells: Sequence[Mapping], path: str):
    """(spreads, masses, Z) of ``path``: Z[i, j] the fraction within the bound at
    masses[i], spreads[j] (nan where the grid has no cell)."""
    cs = [c for c in cells if c["path"] == path]
    spreads = sorted({c["spread"] for c in cs})
    masses = sorted({c["mass_kg"] for c in cs})
    Z = np.full((len(masses), len(spreads)), np.nan)
    for c in cs:
        v = c["within_bound"]["value"]
        Z[masses.index(c["mass_kg"]), spreads.index(c["spread"])] = np.nan if v is None else v
    return np.array(spreads), np.array(masses), Z


def _edges(centres: np.ndarray) -> np.ndarray:
    if len(centres) == 1:
        return np.array([centres[0] - 0.5, centres[0] + 0.5]) if centres[0] > 0.5 else centres[0] * np.array([0.5, 1.5])
    mid = (centres[1:] + centres[:-1]) / 2
    return np.concatenate([[2 * centres[0] - mid[0]], mid, [2 * centres[-1] - mid[-1]]])


def plot_heat_map(cells: Sequence[Mapping], path: str, out: Path, level: float = 0.95) -> Path:
    """Fraction within the bound over spread (x) and link mass (y) for one path."""
    spreads, masses, Z = grid(cells, path)
    if Z.size == 0:
        raise ValueError(f"no cells for path {path!r}")
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    mesh = ax.pcolormesh(100 * _edges(spreads), _edges(masses), Z, vmin=0, vmax=1, cmap="viridis", shading="flat")
    fig.colorbar(mesh, ax=ax, label="fraction of plants within the bound")
    if len(spreads) > 1 and len(masses) > 1 and np.nanmin(Z) < level <= np.nanmax(Z):
        cs = ax.contour(100 * spreads, masses, Z, levels=[level], colors="w", linewidths=1.8)
        ax.clabel(cs, fmt={level: f"{100 * level:g} %"}, fontsize=8)
    if Z.size <= 120:
        for i, m in enumerate(masses):
            for j, s in enumerate(spreads):
                if np.isfinite(Z[i, j]):
                    ax.text(100 * s, m, f"{Z[i, j]:.2f}", ha="center", va="center", fontsize=7,
                            color="k" if Z[i, j] > 0.6 else "w")
    ax.plot(100 * PAPER_POINT[0], PAPER_POINT[1], marker="o", ms=22, mfc="none", mec="C3", mew=2.5,
            ls="none", label="the paper's claim: ±50 %, 10 kg")  # hollow: the cell's number stays legible
    ax.set_xlabel("coefficient spread [± % of the ideal value]")
    ax.set_ylabel("link mass m1 = m2 [kg]")
    n = min(c["n"] for c in cells if c["path"] == path)
    ax.set_title(f"{path}: P(max late |θ̃| ≤ Γ/μ for both joints), ≥ {n} plants per cell")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=8, markerscale=0.5, frameon=False)
    return save_figure(fig, out)


def plot_quantiles(cells: Sequence[Mapping], path: str, out: Path, bound: Sequence[float] = (0.2, 0.2)) -> Path:
    """Late-error quantiles (50, 95, 99 %) against the spread, one colour per mass."""
    cs = sorted((c for c in cells if c["path"] == path), key=lambda c: (c["mass_kg"], c["spread"]))
    masses = sorted({c["mass_kg"] for c in cs})
    styles = dict(zip(QUANTILES, ("-", "--", ":")))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.0), sharey=True)
    for ax, joint, b in zip(axes, JOINTS, bound):
        for colour, m in enumerate(masses):
            mc = [c for c in cs if c["mass_kg"] == m and c["late_error_quantiles_rad"][joint]]
            x = [100 * c["spread"] for c in mc]
            for q, ls in styles.items():
                y = [c["late_error_quantiles_rad"][joint][f"{100 * q:g}"] for c in mc]
                ax.plot(x, y, ls=ls, color=f"C{colour}", marker="o", ms=3,
                        label=f"{m:g} kg, {100 * q:g} %" if joint == "shoulder" else None)
        ax.axhline(b, color="C3", lw=1.2, label=f"bound Γ/μ = {b:g} rad" if joint == "shoulder" else None)
        ax.set_yscale("log")
        ax.set_xlabel("coefficient spread [± %]")
        ax.set_title(f"{joint}: max |θ̃| after the transient")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("late error quantile [rad] (completed plants)")
    fig.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7)
    fig.suptitle(f"{path}: late-error quantiles against the spread")
    return save_figure(fig, out)


def save_map_figures(cells: Sequence[Mapping], out: Path, bound: Sequence[float] = (0.2, 0.2)) -> list[Path]:
    """map_<path>.png and quantiles_<path>.png for every path of ``cells``."""
    out = Path(out)
    paths = sorted({c["path"] for c in cells})
    files = []
    for p in paths:
        files.append(plot_heat_map(cells, p, out / f"map_{p}.png"))
        files.append(plot_quantiles(cells, p, out / f"quantiles_{p}.png", bound))
    return files
