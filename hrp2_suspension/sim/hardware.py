"""The simulated hardware: MuJoCo physics, the robot's sensors (with noise) and its motors.

This is the plant. Controllers only see what a real HRP-2 would give them: encoder angles and
velocities, waist gyro + accelerometer, two ankle 6-axis F/T sensors. Ground truth (CoM, sole
poses, contacts) is exposed separately for metrics and the fall check, never to controllers.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..core.errors import PhysicsError
from ..core.robot import DEFAULT_ROBOT, SIDES, as_slice
from ..core.types import FootWrench, SensorReading
from ..robots.description import RobotDescription
from ..robots.mjcf import simulation_model


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of white sensor noise (0 disables)."""

    gyro: float = 0.01  # rad/s
    accel: float = 0.05  # m/s^2
    force: float = 2.0  # N
    torque: float = 0.2  # Nm
    encoder: float = 1e-5  # rad
    encoder_velocity: float = 2e-3  # rad/s

    @classmethod
    def off(cls) -> SensorNoise:
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class TerrainBox:
    """A box added to the world: obstacles, platforms, low-friction patches."""

    name: str
    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    friction: float = 1.0
    rgba: tuple[float, float, float, float] = (0.8, 0.5, 0.2, 1.0)


class MujocoRobot:
    """The robot and its world in MuJoCo; one :meth:`step` = one physics timestep (1 ms)."""

    def __init__(
        self,
        seed: int = 0,
        noise: SensorNoise | None = None,
        terrain: tuple[TerrainBox, ...] = (),
        floor_height: float = 0.0,
        floor_friction: float = 1.0,
        description: RobotDescription | None = None,
    ) -> None:
        """``description``: the robot (default: the shipped hrp2c)."""
        if description is None:
            from ..robots.description import load_description

            description = load_description(DEFAULT_ROBOT)
        self.description = description
        spec = mujoco.MjSpec.from_file(str(simulation_model(description)))
        floor = spec.geom("floor")
        floor.pos = [0.0, 0.0, floor_height]
        floor.friction = [floor_friction, 0.005, 0.0001]
        for box in terrain:
            spec.worldbody.add_geom(
                name=box.name,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=list(box.center),
                size=list(box.half_size),
                friction=[box.friction, 0.005, 0.0001],
                contype=1,
                conaffinity=3,
                priority=1,  # the floor's friction, not the sole's, governs the contact
                rgba=list(box.rgba),
            )
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        w = mujoco.mjtWarning
        kinds = sorted(int(k) for k in (w.mjWARN_BADQPOS, w.mjWARN_BADQVEL, w.mjWARN_BADQACC))
        self._divergence_warnings = [self.data.warning[k] for k in kinds]
        # the counters as one live numpy view (consecutive in mjtWarning): one call per step
        self._divergence_counts = (
            self.data.warning.number[kinds[0]:kinds[-1] + 1]
            if kinds == list(range(kinds[0], kinds[-1] + 1)) else None
        )
        self._no_divergence = (
            bytes(self._divergence_counts.nbytes) if self._divergence_counts is not None else b""
        )
        self.noise = noise if noise is not None else SensorNoise()
        self.rng = np.random.default_rng(seed)
        n = self.noise
        self._sigma = np.concatenate(
            [np.full(12, n.encoder), np.full(12, n.encoder_velocity), np.full(3, n.gyro),
             np.full(3, n.accel)] + [np.full(3, n.force), np.full(3, n.torque)] * 2
        )
        self._sigma_any = bool(np.any(self._sigma > 0))
        self._imu_frozen: np.ndarray | None = None
        m = self.model
        names = description.joint_names
        self._qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in names])
        self._dadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in names])
        self._act = np.array([m.actuator(n).id for n in names])
        self.torque_limit = np.array([m.actuator_ctrlrange[a, 1] for a in self._act])
        # slices where the addresses are consecutive (they are in the shipped model): a slice
        # copy costs a fraction of a fancy-index gather at 1 kHz
        self._qsel = as_slice(self._qadr)
        self._dsel = as_slice(self._dadr)
        self._asel = as_slice(self._act)

        def sensor_slice(name: str) -> slice:
            s = m.sensor(name)
            return slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))

        self._s = {
            n: sensor_slice(n)
            for n in ("imu_gyro", "imu_accel", "r_ft_force", "r_ft_torque", "l_ft_force",
                      "l_ft_torque")
        }
        # sensordata indices of raw[24:42] (gyro, accel, r force, r torque, l force, l torque)
        self._sidx = np.concatenate([np.arange(sl.start, sl.stop) for sl in self._s.values()])
        self._ssel = as_slice(self._sidx)
        self._raw_size = 24 + self._sidx.shape[0]
        # (raw slice, sensordata slice, negated) runs of consecutive addresses
        parts: list[tuple[slice, slice, bool]] = []
        dst = 24
        for name, sl in self._s.items():
            n_dim = sl.stop - sl.start
            negative = "_ft_" in name
            if parts and parts[-1][1].stop == sl.start and parts[-1][2] == negative:
                last = parts.pop()
                parts.append((slice(last[0].start, dst + n_dim), slice(last[1].start, sl.stop),
                              negative))
            else:
                parts.append((slice(dst, dst + n_dim), sl, negative))
            dst += n_dim
        self._sensor_parts = tuple(parts)
        self.floor_geoms = {m.geom("floor").id} | {m.geom(b.name).id for b in terrain}
        self.sole_geoms = {m.geom("r_sole").id, m.geom("l_sole").id}
        self._waist = m.body(description.base).id
        self._sole_site = {s: m.site(f"{s[0]}_sole_site").id for s in SIDES}
        self._sole_geom = {s: m.geom(f"{s[0]}_sole").id for s in SIDES}

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        return float(self.data.time)

    def set_configuration(self, body_pos: np.ndarray, body_quat_wxyz: np.ndarray,
                          joints: np.ndarray) -> None:
        """Place the robot (velocities zero) and recompute everything derived."""
        d = self.data
        d.qpos[:3] = body_pos
        d.qpos[3:7] = body_quat_wxyz
        d.qpos[self._qadr] = joints
        d.qvel[:] = 0.0
        mujoco.mj_forward(self.model, d)

    def settle(self, servo: object, duration: float) -> None:
        """Let the robot stand on its servos (contacts settle), then restart the clock at 0.

        Sensor noise is not drawn here, so a seed gives the same run whatever the settle time.
        """
        d = self.data
        for _ in range(int(round(duration / self.dt))):
            servo.step(d.qpos[self._qadr], d.qvel[self._dadr])
            self.step(servo.torque)
        d.time = 0.0
        d.qvel[:] = 0.0
        mujoco.mj_forward(self.model, d)

    def step(self, torques: np.ndarray) -> None:
        """Apply motor torques (Nm, clipped by the motors' limits) for one timestep."""
        d = self.data
        d.ctrl[self._asel] = torques
        mujoco.mj_step(self.model, d)
        # MuJoCo resets a diverged state and only counts a warning: make it a fault
        counts = self._divergence_counts
        # (the counters' bytes against zeros: cheaper than a numpy reduction)
        if (counts.tobytes() != self._no_divergence if counts is not None
                else any(w.number > 0 for w in self._divergence_warnings)):
            raise PhysicsError(f"simulation diverged at t = {d.time:.3f} s")

    # ------------------------------------------------------------------ sensors
    def read_sensors(self) -> SensorReading:
        """What the robot's sensors report now (with noise)."""
        d = self.data
        # one vector of every reading: joints (12 + 12), gyro, accel, 2 x (force, torque),
        # filled in place (no temporaries at 1 kHz). With noise, the noise vector is the buffer
        # and the readings are added to it (x + n is n + x exactly); the site sensors report the
        # foot's wrench on its parent, so those are subtracted: ground-on-foot
        if self._sigma_any:
            raw = self.rng.standard_normal(self._raw_size)
            raw *= self._sigma
            raw[0:12] += d.qpos[self._qsel]
            raw[12:24] += d.qvel[self._dsel]
            sd = d.sensordata
            for dst, src, negative in self._sensor_parts:
                if negative:
                    raw[dst] -= sd[src]
                else:
                    raw[dst] += sd[src]
        else:
            raw = np.empty(self._raw_size)
            raw[0:12] = d.qpos[self._qsel]
            raw[12:24] = d.qvel[self._dsel]
            raw[24:] = d.sensordata[self._ssel]
            np.negative(raw[30:], out=raw[30:])
        if self._imu_frozen is not None:
            raw[24:30] = self._imu_frozen
        return SensorReading(
            t=float(d.time),
            joint_pos=raw[0:12],
            joint_vel=raw[12:24],
            gyro=raw[24:27],
            accel=raw[27:30],
            wrenches={
                "right": FootWrench(raw[30:33], raw[33:36]),
                "left": FootWrench(raw[36:39], raw[39:42]),
            },
        )

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The motor drivers' own encoders (no noise, no injected fault): positions (rad) and
        velocities (rad/s), for the bridge's damped hold."""
        d = self.data
        return d.qpos[self._qadr].copy(), d.qvel[self._dadr].copy()

    def push(self, force: tuple[float, float, float]) -> None:
        """An external force (N, world frame) on the waist's centre of mass from now on (zero
        ends it): a push scenario's shove."""
        self.data.xfrc_applied[self._waist, :3] = force

    def freeze_imu(self, reading: SensorReading) -> None:
        """Fault injection: from now on the IMU repeats this reading's gyro and accelerometer."""
        self._imu_frozen = np.concatenate([reading.gyro, reading.accel])

    # ------------------------------------------------------------------ ground truth
    def com(self) -> np.ndarray:
        return self.data.subtree_com[self._waist].copy()

    def waist_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.xpos[self._waist].copy(), self.data.xmat[self._waist].reshape(3, 3).copy()

    def sole_pose(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        sid = self._sole_site[side]
        return self.data.site_xpos[sid].copy(), self.data.site_xmat[sid].reshape(3, 3).copy()

    def floor_contacts(self) -> tuple[set[str], bool]:
        """(soles touching the floor or terrain, whether any other geom touches it)."""
        d = self.data
        soles: set[str] = set()
        other = False
        contact = d.contact  # the active contacts' geoms as two lists, not a struct per contact
        for g1, g2 in zip(contact.geom1.tolist(), contact.geom2.tolist(), strict=True):
            if g1 in self.floor_geoms:
                g = g2
            elif g2 in self.floor_geoms:
                g = g1
            else:
                continue
            if g == self._sole_geom["right"]:
                soles.add("right")
            elif g == self._sole_geom["left"]:
                soles.add("left")
            else:
                other = True
        return soles, other
