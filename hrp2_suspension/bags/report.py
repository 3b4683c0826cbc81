"""The result record and the run's log rebuilt from a bag alone (``hrp2-suspension report``).

The bag's ``sim/ground_truth`` and foot wrenches are scored by the same
:class:`~hrp2_suspension.sim.plant.RunRecorder` as the live run; the judge's part comes from the
``motion_suspension/status`` messages, the references from ``suspension/*``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.robot import SIDES, RobotModel
from ..core.types import SensorReading
from ..spec import Log, RunSpec, complete_tick, run_spec_from_json
from ..wire import topics
from ..wire.convert import (
    MessageError,
    ReleaseWatch,
    ground_truth_from_msg,
    judge_summary_from_status,
    stamp_ns,
    status_values,
    to_ns,
    wrench_from_msg,
)
from .folder import open_bag
from .mcap_io import BagError, require_topics

NEEDED = (topics.RUN_SPEC, topics.GROUND_TRUTH, topics.WRENCH["right"], topics.WRENCH["left"],
          topics.STATUS, f"{topics.SUSPENSION}/zmp_reference", f"{topics.SUSPENSION}/body",
          f"{topics.SUSPENSION}/phase")


def complete_log(log: Log, status: dict[int, dict[str, str]], zmp: dict[int, object],
                 body: dict[int, object], phase: dict[int, object], tick_ns: int) -> None:
    """Fill the references and judge flags of each logged tick from messages kept by stamp
    (references and status of the tick at t are stamped t + one period)."""
    # the controllers' series begin at the first tick the log still holds
    log.judge_ticks = log.truth_ticks - len(log.t)
    for t in log.t:
        key = to_ns(t) + tick_ns
        complete_tick(log, status.get(key, {}), zmp.get(key), body.get(key), phase.get(key))


def report(path: Path) -> tuple[dict, Log, RunSpec]:
    """(result record, log, run spec) of the run recorded in ``path``. Raises BagError."""
    from ..params import settings_from_config
    from ..run_setup import RunSetup
    from ..sim.plant import RunRecorder

    with open_bag(path) as reader:
        require_topics(reader, NEEDED)
        spec: RunSpec | None = None
        wrenches: dict[int, dict[str, object]] = {}
        truths: list[tuple[int, object]] = []
        status: dict[int, dict[str, str]] = {}
        # the suspension's outputs by stamp, in complete_log's order (zmp, body, phase)
        kept: dict[str, dict[int, object]] = {
            f"{topics.SUSPENSION}/{part}": {} for part in ("zmp_reference", "body", "phase")}
        last_status: dict[str, str] = {}
        releases = ReleaseWatch()
        for topic, msgtype, _, data in reader.messages():
            name = topic.lstrip("/")
            if name == topics.RUN_SPEC:
                spec = run_spec_from_json(reader.decode(msgtype, data).data)
            elif name in (topics.WRENCH["right"], topics.WRENCH["left"]):
                msg = reader.decode(msgtype, data)
                side = "right" if name == topics.WRENCH["right"] else "left"
                wrenches.setdefault(stamp_ns(msg.header.stamp), {})[side] = msg
            elif name == topics.GROUND_TRUTH:
                msg = reader.decode(msgtype, data)
                truths.append((stamp_ns(msg.header.stamp), msg))
            elif name == topics.STATUS:
                msg = reader.decode(msgtype, data)
                try:
                    last_status = status_values(msg)
                except MessageError as exc:
                    raise BagError(f"{path}: bad status message: {exc}") from exc
                status[stamp_ns(msg.header.stamp)] = last_status
                releases.see(stamp_ns(msg.header.stamp), last_status)
            elif name in kept:  # phase is a bare Header, the others carry one
                msg = reader.decode(msgtype, data)
                kept[name][stamp_ns(getattr(msg, "header", msg).stamp)] = msg
    if spec is None or not truths:
        raise BagError(f"{path}: no run specification or no ground truth in the bag")
    settings = settings_from_config(robot=spec.robot)
    robot = RobotModel(spec.robot)
    setup = RunSetup.from_spec(spec, settings, robot)
    scenario = setup.scenario
    first = ground_truth_from_msg(truths[0][1])
    g = robot.geometry
    recorder = RunRecorder(spec, settings, setup.gait, float(setup.initial[2]),
                           scenario.ground_height, {s: first.soles[s][0] for s in SIDES},
                           (g.sole_half_length, g.sole_half_width), robot.ft_in_sole)
    for t_ns, msg in truths:
        w = wrenches.get(t_ns, {})
        if len(w) != 2:
            raise BagError(f"{path}: no foot wrenches stamped {t_ns * 1e-9:.3f} s")
        sensors = SensorReading(t=t_ns / 1e9, joint_pos=None, joint_vel=None, gyro=None,
                                accel=None,
                                wrenches={s: wrench_from_msg(w[s])[1] for s in SIDES})
        recorder.add(ground_truth_from_msg(msg), sensors)
    if scenario.events and recorder.t_disturbance is None:
        recorder.t_disturbance = scenario.events[0].t
    complete_log(recorder.log, status, *kept.values(), to_ns(settings.pattern.dt))
    judge = judge_summary_from_status(last_status)
    judge["released_stops"] = releases.released
    result = recorder.result(judge, 0.0, "bag")
    result["bag"] = str(path)
    return result, recorder.log, spec


MARKER_TOPICS = (topics.ROBOT_MARKERS, topics.SUSPENSION_MARKERS)


def marker_frames(path: Path, times: list[float]) -> list[tuple[float, list, list]]:
    """[(t, robot markers, suspension markers)] for each of ``times`` (s): the bag's
    ``viz/robot`` array nearest to it and the ``viz/suspension`` array nearest to that.
    Raises BagError for a bag without them (recorded before they existed)."""
    if not times:
        raise ValueError("no frame times given")
    arrays: dict[str, dict[int, bytes]] = {t: {} for t in MARKER_TOPICS}
    with open_bag(path) as reader:
        require_topics(reader, MARKER_TOPICS)
        msgtype = reader.msgtype(topics.ROBOT_MARKERS)
        for topic, _, log_ns, data in reader.messages(topics=list(MARKER_TOPICS)):
            arrays[topic.lstrip("/")][log_ns] = data
        for topic, found in arrays.items():
            if not found:
                raise BagError(f"{path}: no {topic} message")
        stamps = {topic: np.array(sorted(found)) for topic, found in arrays.items()}

        def nearest(topic: str, ns: int) -> int:
            return int(stamps[topic][int(np.argmin(np.abs(stamps[topic] - ns)))])

        frames = []
        for t in times:
            ns = nearest(topics.ROBOT_MARKERS, to_ns(t))
            # the judge's arrays are on the grid of its reference times: the nearest one
            robot = reader.decode(msgtype, arrays[topics.ROBOT_MARKERS][ns]).markers
            overlay = reader.decode(msgtype, arrays[topics.SUSPENSION_MARKERS][
                nearest(topics.SUSPENSION_MARKERS, ns)]).markers
            frames.append((ns / 1e9, list(robot), list(overlay)))
    return frames


def write_report(path: Path, json_path: Path | None, plot_path: Path | None,
                 frames_path: Path | None = None, frame_dt: float = 0.25) -> dict:
    """The result record (``json_path``), Figs 5-6 (``plot_path``) and a photo strip drawn
    from the marker streams alone (``frames_path``, a frame every ``frame_dt`` s)."""
    result, log, _ = report(path)
    if frames_path is not None:
        from ..frames import frame_times, render_marker_strip

        end = float(log.t[-1]) if len(log.t) else 0.0
        render_marker_strip(marker_frames(path, frame_times(result, frame_dt, end)),
                            frames_path)
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(result, indent=2) + "\n")
    if plot_path is not None:
        from ..params import settings_from_config
        from ..plots import plot_run

        plot_run(log, result, settings_from_config().judge, plot_path)
    return result
