"""The experiments of Section VI: the twelve runs, the paper's figures, their scenario data."""
from __future__ import annotations

__all__ = ["PAPER_EXPERIMENTS", "FIGURES", "experiment_data"]

# (name, section, path, coefficient set, link mass [kg])
PAPER_EXPERIMENTS = [
    *(("spline_%s" % s, "VI.A", "spline", s, 10.0) for s in ("set1", "set2", "set3")),
    *(("line_%s" % s, "VI.B", "line", s, 10.0) for s in ("set1", "set2", "set3")),
    *(("circle_%s" % s, "VI.C", "circle", s, 10.0) for s in ("set1", "set2", "set3")),
    *(("spline_%s_20kg" % s, "VI.D", "spline", s, 20.0) for s in ("set1", "set2", "set3")),
]

# the paper's figures: figure -> (kind, experiments)
FIGURES = {
    "fig04_spline_path_set1": ("path", "spline_set1"),
    "fig05_spline_effort_set1": ("effort", "spline_set1"),
    "fig06_spline_elbow_errors": ("errors", "spline"),
    "fig07_line_path_set3": ("path", "line_set3"),
    "fig08_line_effort_set3": ("effort", "line_set3"),
    "fig09_line_elbow_errors": ("errors", "line"),
    "fig10_circle_path_set1": ("path", "circle_set1"),
    "fig11_circle_effort_set1": ("effort", "circle_set1"),
    "fig12_circle_elbow_errors": ("errors", "circle"),
    "fig13_spline_effort_set1_20kg": ("effort", "spline_set1_20kg"),
}


def experiment_data(name: str, length_unit: str = "m") -> dict:
    """Scenario data (TOML-shaped) of one experiment of Section VI."""
    for n, section, path, cset, mass in PAPER_EXPERIMENTS:
        if n == name:
            return {
                "name": n,
                "description": f"Section {section}: {path} path, plant coefficients {cset}, m1 = m2 = {mass:g} kg",
                "arm": {"m1": mass, "m2": mass},
                "actuator": {"length_unit": length_unit},
                "shoulder": {"set": cset},
                "elbow": {"set": cset},
                "controller": {"model_set": "ideal"},
                "path": {"kind": path},
                "experiment": {"stop_time": 5.0, "step": 0.01, "transient": 1.0},
            }
    raise KeyError(name)
