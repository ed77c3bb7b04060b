"""TrajectorySource: the Section VI paths as an FMI 2.0 co-simulation unit (thin adapter).

No inputs. Path parameters → ``pmarm_models.paths.joint_reference`` → outputs at the
unit's current time t: after initialization t is the start time, after doStep(t, h) it
is t + h; the path is evaluated at t + time_offset. A sampled path is a ``t,x,y`` CSV
inside the FMU's resources folder (``path_file``). A point out of reach fails the step
(fmi2Discard, error naming the time and the point; the unit stays at t) or, at the
start time, the initialization.
"""
from __future__ import annotations

from typing import Any


from pmarm_models.errors import WorkspaceError
from pmarm_models.paths import joint_reference

from fmus import parameters
from fmus.interface import TRAJECTORY
from fmus._slave import PmarmSlave


class TrajectorySource(PmarmSlave, interface=TRAJECTORY, parameters=parameters.TRAJECTORY_PARAMETERS):
    def __init__(self, **kwargs: Any):
        super().__init__(**kwargs)
        self.point = None  # (PathPoint, JointReference) at self.time

    def _configure(self, params):
        return parameters.trajectory_from(params, self.resources)  # (path, arm, time offset)

    def _reference_at(self, t: float):
        path, arm, offset = self.config
        try:
            return joint_reference(path, t + offset, arm)
        except WorkspaceError as exc:
            if offset:
                raise WorkspaceError(f"{exc} (path time = simulation time {t:.6g} s + time_offset {offset:.6g} s)") from None
            raise

    def _reset_unit(self) -> None:
        self.point = self._reference_at(self.time)

    def _evaluate(self):
        p, ref = self.point
        return {
            "theta1_ref": ref.theta[0], "theta2_ref": ref.theta[1],
            "dtheta1_ref": ref.dtheta[0], "dtheta2_ref": ref.dtheta[1],
            "ddtheta1_ref": ref.ddtheta[0], "ddtheta2_ref": ref.ddtheta[1],
            "x_ref": p.x, "y_ref": p.y,
        }

    def _step(self, t: float, h: float) -> None:
        self.point = self._reference_at(t + h)

    def _unit_state(self):
        return {}  # the point is a function of the time

    def _restore_unit_state(self, state) -> None:
        self.point = self._reference_at(self.time) if self.config is not None else None
