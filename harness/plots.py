"""Figures like the paper's: spatial path (Figs. 4, 7, 10), control effort and pressures
(Figs. 5, 8, 11, 13), joint tracking errors with the ±Γ/μ bound (Figs. 6, 9, 12)."""
from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from pmarm_models.muscle import P_MAX_KPA, P_MIN_KPA  # noqa: E402

from .results import RUN_FIGURES, Result, write_atomic  # noqa: E402

__all__ = ["plot_path", "plot_effort", "plot_errors", "plot_error_comparison", "save_run_figures"]



def save_figure(fig, path: Path) -> Path:
    """``fig`` as a PNG at ``path``, written atomically; the figure is closed."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    write_atomic(Path(path), lambda f: f.write(buf.getvalue()), mode="wb")
    return Path(path)




def plot_path(r: Result, title: str, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(5.5, 5))
    ax.plot(r["trajectory.x_ref"], r["trajectory.y_ref"], "k--", lw=1.5, label="desired")
    ax.plot(r["plant.x"], r["plant.y"], "C0", lw=1.5, label="actual")
    ax.plot(r["plant.x"][:1], r["plant.y"][:1], "C0o", ms=4)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    save_figure(fig, path)


def plot_effort(r: Result, title: str, path: Path) -> None:
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    t = r.time
    a1.plot(t, r["controller.dp_s"], label=r"$\Delta p_s$")
    a1.plot(t, r["controller.dp_e"], label=r"$\Delta p_e$")
    a1.set_ylabel("control effort [kPa]")
    a1.grid(alpha=0.3)
    a1.legend()
    for name, lab in (("P_bs", "$P_{bs}$"), ("P_ts", "$P_{ts}$"), ("P_be", "$P_{be}$"), ("P_te", "$P_{te}$")):
        a2.plot(t, r[f"plant.{name}"], label=lab)
    a2.axhspan(P_MIN_KPA, P_MAX_KPA, color="g", alpha=0.08, label="valid band")
    a2.axhline(P_MIN_KPA, color="g", lw=0.8)
    a2.axhline(P_MAX_KPA, color="g", lw=0.8)
    a2.set_ylabel("muscle pressure [kPa]")
    a2.set_xlabel("t [s]")
    a2.grid(alpha=0.3)
    a2.legend(ncol=5, fontsize=8)
    a1.set_title(title)
    save_figure(fig, path)


def plot_errors(r: Result, bound: tuple[float, float], title: str, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 4))
    t = r.time
    ax.plot(t, r["plant.theta1"] - r["trajectory.theta1_ref"], label="shoulder $\\tilde\\theta_1$")
    ax.plot(t, r["plant.theta2"] - r["trajectory.theta2_ref"], label="elbow $\\tilde\\theta_2$")
    for b in bound:
        ax.axhline(b, color="r", ls="--", lw=0.8)
        ax.axhline(-b, color="r", ls="--", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tracking error [rad]")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title + f"  (bound ±Γ/μ = ±{bound[0]:g} rad)")
    save_figure(fig, path)


def plot_error_comparison(results: dict[str, Result], joint: int, bound: float, title: str, path: Path) -> None:
    """One joint's error for several plants (the paper's Figs. 6, 9, 12: the elbow)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    key = f"theta{joint}"
    for label, r in results.items():
        ax.plot(r.time, r[f"plant.{key}"] - r[f"trajectory.{key}_ref"], label=label)
    ax.axhline(bound, color="r", ls="--", lw=0.8, label=f"±Γ/μ = ±{bound:g} rad")
    ax.axhline(-bound, color="r", ls="--", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(("shoulder" if joint == 1 else "elbow") + " tracking error [rad]")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    save_figure(fig, path)


def save_run_figures(r: Result, bound: tuple[float, float], title: str, out: Path) -> list[Path]:
    """path.png, effort.png, errors.png in ``out``."""
    out = Path(out)
    files = [out / name for name in RUN_FIGURES]
    plot_path(r, title, files[0])
    plot_effort(r, title, files[1])
    plot_errors(r, bound, title, files[2])
    return files
