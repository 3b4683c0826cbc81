"""Ready-made views of a run for Foxglove and RViz, written from the graph's topic names and the
shipped judge settings (``python -m hrp2_suspension.viewers`` rewrites ``config/foxglove`` and
``config/rviz``; a test checks the committed files are these and that every topic and message
path they name is in a recorded bag, with that type and field).

- Foxglove (``config/foxglove/hrp2_suspension.json``, "Import layout"): the 3D view of
  ``viz/robot`` and ``viz/suspension``, and plots of the paper's Fig 5 (phi_err against
  phi_threshold; Eflag, Jflag, Aflag, Sflag; the counter against count_max) and Fig 6 (ZMP x and
  y, measured and reference, with the CoM). The judge's values are the ``motion_suspension/status``
  key/values (Foxglove plots a number held in a string).
- RViz (``config/rviz/hrp2_suspension.rviz``, ``rviz2 -d``): a grid and both marker arrays in the
  ``world`` frame (no TF needed: the markers are in the fixed frame itself).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from .params import settings_from_config
from .wire import topics
from .wire.qos import qos_for
from .wire.topics import normalize_topic

ROOT = Path(__file__).resolve().parent.parent
FOXGLOVE = ROOT / "config" / "foxglove" / "hrp2_suspension.json"
RVIZ = ROOT / "config" / "rviz" / "hrp2_suspension.rviz"


def status_path(key: str) -> str:
    """The Foxglove message path of one key of the judge's status."""
    return (f"{normalize_topic(topics.STATUS)}.status[0].values[:]"
            f'{{key=="{key}"}}.value')


def _series(value: str, label: str, color: str) -> dict[str, Any]:
    return {"value": value, "enabled": True, "timestampMethod": "receiveTime", "label": label,
            "color": color}


def _plot(title: str, series: list[dict[str, Any]], y_min: float | None = None,
          y_max: float | None = None) -> dict[str, Any]:
    config: dict[str, Any] = {"foxglovePanelTitle": title, "paths": series, "showLegend": True,
                              "legendDisplay": "top", "xAxisVal": "timestamp", "isSynced": True}
    if y_min is not None:
        config["minYValue"] = y_min
    if y_max is not None:
        config["maxYValue"] = y_max
    return config


def foxglove_layout() -> dict[str, Any]:
    judge = settings_from_config().judge
    zmp = normalize_topic(topics.ZMP)
    zmp_ref = normalize_topic(f"{topics.SUSPENSION}/zmp_reference")
    pattern_ref = normalize_topic(f"{topics.PATTERN}/zmp_reference")
    com = normalize_topic(f"{topics.SUSPENSION}/body") + ".poses[3].position"  # PoseArray [3]
    configs = {
        "3D!robot": {
            "followTf": "world", "followMode": "follow-none",
            "cameraState": {"distance": 4.0, "perspective": True, "phi": 70.0, "thetaOffset": -90.0,
                            "target": [1.0, 0.0, 0.5], "targetOffset": [0.0, 0.0, 0.0],
                            "targetOrientation": [0.0, 0.0, 0.0, 1.0], "fovy": 45.0,
                            "near": 0.05, "far": 500.0},
            "topics": {normalize_topic(topics.ROBOT_MARKERS): {"visible": True},
                       normalize_topic(topics.SUSPENSION_MARKERS): {"visible": True}},
            "layers": {"grid": {"visible": True, "frameLocked": True, "label": "Grid",
                                "instanceId": "grid", "layerId": "foxglove.Grid", "size": 10,
                                "divisions": 20, "lineWidth": 1, "color": "#248eff",
                                "position": [0, 0, 0], "rotation": [0, 0, 0], "order": 1}},
        },
        "Plot!fig5_posture": _plot("Fig 5: posture error phi_err (rad)", [
            _series(status_path("posture.value"), "phi_err", "#1f77b4"),
            _series(repr(judge.posture_threshold), "phi_threshold", "#d62728"),
        ]),
        "Plot!fig5_flags": _plot("Fig 5: Eflag, Jflag (posture), Aflag, Sflag", [
            _series(status_path("posture.eflag"), "Eflag_phi", "#1f77b4"),
            _series(status_path("posture.jflag"), "Jflag_phi", "#ff7f0e"),
            _series(status_path("aflag"), "Aflag", "#2ca02c"),
            _series(status_path("sflag"), "Sflag", "#d62728"),
        ], -0.1, 1.1),
        "Plot!fig5_count": _plot("Fig 5: count_phi (ticks)", [
            _series(status_path("posture.count"), "count_phi", "#1f77b4"),
            _series(str(judge.posture_count_max), "count_phi_max", "#d62728"),
        ]),
        "Plot!fig6_x": _plot("Fig 6: ZMP x and CoM x (m)", [
            _series(f"{zmp}.point.x", "ZMP measured", "#d62728"),
            _series(f"{zmp_ref}.point.x", "ZMP reference (suspension)", "#1f77b4"),
            _series(f"{pattern_ref}.point.x", "ZMP reference (pattern)", "#aec7e8"),
            _series(f"{com}.x", "CoM reference", "#2f2f2f"),
        ]),
        "Plot!fig6_y": _plot("Fig 6: ZMP y and CoM y (m)", [
            _series(f"{zmp}.point.y", "ZMP measured", "#d62728"),
            _series(f"{zmp_ref}.point.y", "ZMP reference (suspension)", "#1f77b4"),
            _series(f"{pattern_ref}.point.y", "ZMP reference (pattern)", "#aec7e8"),
            _series(f"{com}.y", "CoM reference", "#2f2f2f"),
        ]),
    }
    plots = {"first": {"first": "Plot!fig5_posture",
                       "second": {"first": "Plot!fig5_flags", "second": "Plot!fig5_count",
                                  "direction": "column", "splitPercentage": 55},
                       "direction": "column", "splitPercentage": 40},
             "second": {"first": "Plot!fig6_x", "second": "Plot!fig6_y",
                        "direction": "column", "splitPercentage": 50},
             "direction": "column", "splitPercentage": 60}
    return {"configById": configs, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0},
            "layout": {"first": "3D!robot", "second": plots, "direction": "row",
                       "splitPercentage": 50}}


def _rviz_qos(topic: str) -> str:
    """The Topic block of an RViz display: the stream's own reliability and durability (a
    transient-local reader gets the last seconds of markers on joining)."""
    qos = qos_for(topic)
    reliable = "Reliable" if qos.reliability.name == "RELIABLE" else "Best Effort"
    durable = "Transient Local" if qos.durability.name == "TRANSIENT_LOCAL" else "Volatile"
    return (f"      Topic:\n        Depth: 5\n        Durability Policy: {durable}\n"
            f"        History Policy: Keep Last\n        Reliability Policy: {reliable}\n"
            f"        Value: {normalize_topic(topic)}\n")


def rviz_config() -> str:
    displays = "".join(
        f"    - Class: rviz_default_plugins/MarkerArray\n      Enabled: true\n"
        f"      Name: {name}\n      Namespaces: {{}}\n{_rviz_qos(topic)}      Value: true\n"
        for name, topic in (("Robot", topics.ROBOT_MARKERS),
                            ("Motion suspension", topics.SUSPENSION_MARKERS)))
    return f"""# written by `python -m hrp2_suspension.viewers`
# open with: rviz2 -d config/rviz/hrp2_suspension.rviz
Panels:
  - Class: rviz_common/Displays
    Name: Displays
  - Class: rviz_common/Views
    Name: Views
  - Class: rviz_common/Time
    Name: Time
Visualization Manager:
  Class: ""
  Displays:
    - Alpha: 0.5
      Cell Size: 0.5
      Class: rviz_default_plugins/Grid
      Color: 160; 160; 164
      Enabled: true
      Line Style:
        Line Width: 0.03
        Value: Lines
      Name: Grid
      Normal Cell Count: 0
      Offset:
        X: 0
        Y: 0
        Z: 0
      Plane: XY
      Plane Cell Count: 20
      Reference Frame: <Fixed Frame>
      Value: true
{displays}  Enabled: true
  Global Options:
    Background Color: 48; 48; 48
    Fixed Frame: world
    Frame Rate: 30
  Name: root
  Tools:
    - Class: rviz_default_plugins/Interact
      Hide Inactive Objects: true
    - Class: rviz_default_plugins/MoveCamera
    - Class: rviz_default_plugins/Select
    - Class: rviz_default_plugins/FocusCamera
    - Class: rviz_default_plugins/Measure
      Line color: 128; 128; 0
  Value: true
  Views:
    Current:
      Class: rviz_default_plugins/Orbit
      Distance: 4
      Focal Point:
        X: 1
        Y: 0
        Z: 0.5
      Name: Current View
      Near Clip Distance: 0.01
      Pitch: 0.35
      Target Frame: <Fixed Frame>
      Value: Orbit (rviz)
      Yaw: 4.71
    Saved: ~
"""


def files() -> dict[Path, str]:
    """Each view's file and its text."""
    return {FOXGLOVE: json.dumps(foxglove_layout(), indent=2) + "\n", RVIZ: rviz_config()}


def main() -> int:
    for path, text in files().items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
