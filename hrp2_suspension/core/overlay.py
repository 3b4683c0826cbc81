"""What a viewer draws over the robot for the Motion Suspension System (the quantities of the
paper's Fig 6 and the judge's state of Fig 5), from one tick's output references and judge
state. ROS-free: the message is built by
:func:`hrp2_suspension.wire.markers.suspension_markers_msg`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .capture import capture_point
from .geometry import sole_corners, support_polygon
from .judge import JudgeState
from .robot import SIDES, LegGeometry
from .types import References

# the judge's state as a colour (r, g, b): walking green, judged yellow, suspending orange,
# stopped red (the SuspensionState values)
STATE_COLOURS: dict[str, tuple[float, float, float]] = {
    "walking": (0.2, 0.75, 0.3),
    "judged": (0.95, 0.8, 0.1),
    "suspending": (1.0, 0.5, 0.05),
    "stopped": (0.85, 0.15, 0.15),
}


@dataclass(frozen=True)
class SuspensionOverlay:
    """One tick of the suspension's output, for drawing (world frame, m).

    ``capture_point``: xi = c + c_dot / omega with omega = sqrt(g / z_c) (the instantaneous
    capture point of the linear inverted pendulum of eq 13's model), from the reference CoM.
    ``support_polygon``: the convex hull (k, 2) of the soles the reference stands on (the
    support sole in single support). ``footprints``: each reference sole's outline (4, 2) and
    height; ``held``: the suspension motion has begun (t >= t_s, eq 9), so these are the
    footprints it holds the robot on.
    """

    t: float
    zmp_reference: np.ndarray
    com: np.ndarray
    capture_point: np.ndarray
    support_polygon: np.ndarray
    footprints: dict[str, tuple[np.ndarray, float]]
    held: bool
    state: str
    label: str

    @property
    def colour(self) -> tuple[float, float, float]:
        return STATE_COLOURS.get(self.state, (0.6, 0.6, 0.6))

    @property
    def floor_z(self) -> float:
        """Height of the lower reference sole (where the ZMP lies), m."""
        return min(z for _, z in self.footprints.values())


def suspension_overlay(out: References, state: JudgeState, system_state: str,
                       geometry: LegGeometry, z_c: float) -> SuspensionOverlay:
    """The overlay of one tick: ``out`` the Motion Suspension System's output references,
    ``state`` the judge after the tick, ``z_c`` the pendulum height (m)."""
    capture = capture_point(out.com, out.com_vel, z_c)  # ValueError for z_c <= 0
    hl, hw = geometry.sole_half_length, geometry.sole_half_width
    yaw = {s: float(out.sole_rpy[s][2]) for s in SIDES}
    footprints = {s: (sole_corners(out.soles[s], yaw[s], hl, hw), float(out.soles[s][2]))
                  for s in SIDES}
    standing = [out.support] if out.support is not None else list(SIDES)
    polygon = support_polygon(out.soles, yaw, standing, hl, hw)
    label = system_state
    if state.trigger is not None and state.t_judge is not None:
        label += f" ({state.trigger.value} at {state.t_judge:.2f} s)"
    return SuspensionOverlay(
        t=out.t, zmp_reference=np.asarray(out.zmp[:2], dtype=float).copy(),
        com=np.asarray(out.com, dtype=float).copy(), capture_point=capture,
        support_polygon=polygon, footprints=footprints,
        held=state.t_s is not None and out.t >= state.t_s, state=system_state, label=label)
