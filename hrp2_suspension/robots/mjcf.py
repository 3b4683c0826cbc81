"""The simulation model of a robot file: the MJCF MuJoCo simulates.

An MJCF model is simulated as it is: it holds the free joint, the floor, a box sole per foot
(``{r,l}_sole``, with the ``{r,l}_sole_site`` sites), the F/T sites ``{r,l}_ft`` and the IMU
site ``imu`` with their sensors, and a torque motor per leg joint, under the names the
shipped ``hrp2c.xml`` uses (docs/new-robot.md, "An MJCF model"). A URDF model is read by
Pinocchio (``robot check`` gives its figures) but not simulated yet: building its MJCF
(meshes converted, locked joints folded, soles and sensors added) is the next step of
"A humanoid is a file".
"""

from __future__ import annotations

from pathlib import Path

from .description import DescriptionError, RobotDescription


def simulation_model(desc: RobotDescription) -> Path:
    """The MJCF file MuJoCo simulates for ``desc`` (DescriptionError for a URDF model)."""
    path = desc.model.resolve(desc.source)
    if desc.model.is_urdf:
        raise DescriptionError(desc.source, f"model.{desc.model.kind}",
                               f"{path.name}: a URDF model is not simulated yet (its figures "
                               "are: robot check --stand 0)")
    return path
