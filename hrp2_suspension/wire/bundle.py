"""``sensors/tick``: the 1 kHz sensor samples of one 5 ms tick in one message, for the 5 ms
nodes in another process than the bridge.

Those nodes need every IMU sample (their attitude filters run at 1 kHz) and the other samples
only by the tick, yet each sample was a delivery of its own: 4 per ms and node. On this 2-core
machine a 12-joint JointState over shared memory costs its writer 85-89 us and each reader
90-100 us of rclpy and Fast DDS (measured: 6000 messages), whatever the QoS's depth: the
messages, not the computation, took most of a five-process lockstep run. The bridge
publishes the four streams as ever (for the servo, bags and tools) and, while someone listens,
this bundle at each tick's instant: the samples of the steps after the previous tick's, up to
and including this one.

Type ``std_msgs/Float64MultiArray``: ``layout.dim`` = [("step", rows, rows * FIELDS),
("field", FIELDS, FIELDS)], ``data`` row-major, one row per physics step (:data:`COLUMNS`):
its stamp in ns, whether each stream has a sample at that step (1.0, or 0.0 for a sample the
hardware did not send) and the values the four stream messages carry (gyro, accel; per foot
force, torque; joint position, velocity). Float64 holds every stamp of a run exactly (whole
ns below 2^53, 104 days) and passes NaN and Inf on as they are: a corrupt sample meets the same
checks in the reader as on its own topic.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..core.errors import MessageError
from ..core.robot import N_JOINTS, SIDES
from ..core.types import FootWrench
from . import topics
from .cdr import (
    IMPLAUSIBLE,
    float64_array_cdr,
    imu_cdr,
    joint_state_cdr,
    message_from_cdr,
    wrench_cdr,
)
from .joints import JointOrder

STREAMS = ("imu", "right", "left", "joints")  # the presence flags, in column order
COLUMNS: tuple[str, ...] = (
    "stamp_ns", *(f"has_{s}" for s in STREAMS),
    "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z",
    *(f"{side}_{q}_{a}" for side in SIDES for q in ("force", "torque") for a in "xyz"),
    *(f"q_{i}" for i in range(N_JOINTS)), *(f"dq_{i}" for i in range(N_JOINTS)),
)
FIELDS = len(COLUMNS)
_WRENCH = {"right": slice(11, 17), "left": slice(17, 23)}
_JOINTS = slice(23, 23 + 2 * N_JOINTS)


@dataclass
class StepSamples:
    """The sensor samples of one physics step (None: that stream sent none)."""

    stamp_ns: int
    imu: tuple[np.ndarray, np.ndarray] | None  # gyro, accel
    wrenches: dict[str, FootWrench | None]
    joints: tuple[np.ndarray, np.ndarray] | None  # position, velocity


StreamSample = tuple[np.ndarray, np.ndarray] | FootWrench


def step_messages(step: StepSamples, effort: np.ndarray | None = None, *,
                  joints: JointOrder | None = None
                  ) -> list[tuple[str, StreamSample, Callable[[], bytes]]]:
    """The step's samples as their topics carry them, in the order the bridge sends them: the
    IMU, the wrenches, the joint states last (a step's joint sample says that its sensors are
    out), each as (topic, sample, its CDR bytes when asked; the joint states with ``effort``).
    A stream that sent nothing is left out."""
    t = step.stamp_ns / 1e9
    out: list[tuple[str, StreamSample, Callable[[], bytes]]] = []
    imu, joint_sample = step.imu, step.joints
    if imu is not None:
        out.append((topics.IMU, imu, lambda: imu_cdr(t, *imu)))
    for side, w in step.wrenches.items():
        if w is not None:
            out.append((topics.WRENCH[side], w, lambda side=side, w=w: wrench_cdr(t, side, w)))
    if joint_sample is not None:
        out.append((topics.JOINT_STATES, joint_sample,
                    lambda: joint_state_cdr(t, joint_sample[0], joint_sample[1], effort,
                                            joints=joints)))
    return out


def bundle_row(step: StepSamples) -> np.ndarray:
    """One row of the bundle (:data:`COLUMNS`)."""
    row = np.zeros(FIELDS)
    row[0] = float(step.stamp_ns)
    if step.imu is not None:
        row[1] = 1.0
        row[5:8], row[8:11] = step.imu
    for i, side in enumerate(SIDES):
        w = step.wrenches.get(side)
        if w is not None:
            row[2 + i] = 1.0
            cols = _WRENCH[side]
            row[cols.start:cols.start + 3], row[cols.start + 3:cols.stop] = w.force, w.torque
    if step.joints is not None:
        row[4] = 1.0
        row[23:23 + N_JOINTS], row[23 + N_JOINTS:_JOINTS.stop] = step.joints
    return row


def _table(rows: Iterable[np.ndarray]) -> np.ndarray:
    rows = list(rows)
    return np.vstack(rows) if rows else np.zeros((0, FIELDS))


def _dims(n: int) -> list[tuple[str, int, int]]:
    return [("step", n, n * FIELDS), ("field", FIELDS, FIELDS)]


def bundle_msg(rows: Iterable[np.ndarray]) -> Float64MultiArray:
    """The ``sensors/tick`` message of ``rows`` (each from :func:`bundle_row`), in step order."""
    table = _table(rows)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)
                      for label, size, stride in _dims(table.shape[0])]
    msg.data = table.ravel()
    return msg


def bundle_cdr(rows: Iterable[np.ndarray]) -> bytes:
    """The bytes of :func:`bundle_msg` (what the bridge publishes)."""
    table = _table(rows)
    return float64_array_cdr(_dims(table.shape[0]), table)


def bundle_from_cdr(data: bytes) -> Iterator[StepSamples]:
    """The steps of a serialized bundle, in its order; MessageError for bytes that are no
    bundle of this layout (checked before any step is given)."""
    return bundle_steps(bundle_table(data))


def bundle_table(data: bytes) -> np.ndarray:
    """The table (one row per step, :data:`COLUMNS`) of a serialized bundle, read in place
    when the bytes are as :func:`bundle_cdr` writes them; MessageError for bytes that are no
    bundle of this layout. Its stamps and presence flags are checked, not its values."""
    table = _as_written(data)
    if table is None:  # not as bundle_cdr writes it: read as any writer's message
        msg = message_from_cdr(data, Float64MultiArray)
        dims = [(d.label, d.size) for d in msg.layout.dim]
        if len(dims) != 2 or dims[0][0] != "step" or dims[1] != ("field", FIELDS):
            raise MessageError(f"sensor bundle: layout {dims}, expected [('step', n), "
                               f"('field', {FIELDS})]")
        values = np.asarray(msg.data, dtype=float)
        rows = dims[0][1]
        if msg.layout.data_offset != 0 or values.shape != (rows * FIELDS,):
            raise MessageError(f"sensor bundle: {values.size} values for {rows} steps of "
                               f"{FIELDS}")
        table = values.reshape(rows, FIELDS)
    stamps = table[:, 0]
    flags = table[:, 1:5]
    if not (np.all(np.isfinite(stamps)) and np.all(stamps >= 0)
            and np.all(stamps == np.round(stamps)) and np.all(np.diff(stamps) > 0)):
        raise MessageError("sensor bundle: stamps not whole, increasing ns")
    if not np.all((flags == 0.0) | (flags == 1.0)):
        raise MessageError("sensor bundle: presence flags other than 0 and 1")
    return table


def row_samples(row: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray], FootWrench,
                                          FootWrench, tuple[np.ndarray, np.ndarray]]:
    """A row's (gyro, accel), right and left wrench and (position, velocity) as views into
    it, whatever its presence flags say (the caller reads them)."""
    r, left = _WRENCH["right"], _WRENCH["left"]
    return ((row[5:8], row[8:11]),
            FootWrench(row[r.start:r.start + 3], row[r.start + 3:r.stop]),
            FootWrench(row[left.start:left.start + 3], row[left.start + 3:left.stop]),
            (row[23:23 + N_JOINTS], row[23 + N_JOINTS:_JOINTS.stop]))


def sane_table(table: np.ndarray) -> bool:
    """Every value of every row finite and within ``cdr.IMPLAUSIBLE`` (an absent stream's
    columns are zeros): its samples can go on without their topics' checks one by one."""
    values = table[:, 5:]
    return bool(np.isfinite(values).all()) and (values.size == 0
                                                or float(np.abs(values).max()) <= IMPLAUSIBLE)


@functools.lru_cache(maxsize=16)
def _head(rows: int) -> bytes:
    """What :func:`bundle_cdr` writes before the values of ``rows`` steps."""
    return float64_array_cdr(_dims(rows), np.zeros(rows * FIELDS))[:-8 * rows * FIELDS]


def _as_written(data: bytes) -> np.ndarray | None:
    """The table of a bundle exactly as :func:`bundle_cdr` writes it (its layout bytes, the
    padding zero), read in place; None for any other bytes."""
    if len(data) < 24:
        return None
    rows = struct.unpack_from("<I", data, 20)[0]  # the "step" dimension's size
    if rows > 1000:
        return None
    head = _head(rows)
    if len(data) != len(head) + 8 * rows * FIELDS or not data.startswith(head):
        return None
    return np.frombuffer(data, "<f8", offset=len(head)).reshape(rows, FIELDS)


def bundle_steps(table: np.ndarray) -> Iterator[StepSamples]:
    """The steps of a bundle's table (:func:`bundle_table`), each sample a view into a copy
    of its row (not into the message's bytes)."""
    for row in table:
        has = row[1:5].tolist()
        imu, right, left, joints = row_samples(row.copy())
        yield StepSamples(int(row[0]), imu if has[0] else None,
                          {"right": right if has[1] else None, "left": left if has[2] else None},
                          joints if has[3] else None)
