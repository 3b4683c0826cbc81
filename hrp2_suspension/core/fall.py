"""The one definition of "fell", used by every run, test and report."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WAIST_HEIGHT_RATIO = 0.5  # fell below 50 % of the nominal waist height
MAX_TILT = np.deg2rad(30.0)  # fell beyond 30 degrees of trunk tilt


@dataclass(frozen=True)
class FallState:
    """Ground-truth inputs of the fall check at one instant."""

    waist_height: float  # m above the floor
    nominal_waist_height: float  # m
    tilt: float  # angle between the trunk's z axis and the vertical, rad
    non_sole_contact: bool  # any geom other than the soles touches the floor


def fall_reason(state: FallState) -> str | None:
    """Why the robot counts as fallen, or None: waist height < 50 % of nominal, trunk tilt > 30°,
    or any geom other than the soles touching the floor."""
    if state.waist_height < WAIST_HEIGHT_RATIO * state.nominal_waist_height:
        return "waist_low"
    if state.tilt > MAX_TILT:
        return "tilt"
    if state.non_sole_contact:
        return "body_contact"
    return None


def tilt_of(rotation: np.ndarray) -> float:
    """Angle between a frame's z axis and the world vertical, rad."""
    # min/max on the float: np.clip costs more than the rest of this per-tick check
    return float(np.arccos(min(max(float(rotation[2, 2]), -1.0), 1.0)))
