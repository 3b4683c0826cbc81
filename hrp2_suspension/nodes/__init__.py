"""The five node processes and their helpers (recorder, replay)."""

import sys

_NODE_MODULES = ("mujoco_bridge", "pattern_generator", "motion_suspension", "stabilizer",
                 "joint_servo", "compose")

# `python -m hrp2_suspension.nodes.<node>` imports this package before the node's module and
# its slow imports (rclpy, MuJoCo, numpy): handle SIGINT/SIGTERM from here on (sys.argv[0] is
# "-m" while runpy locates the module; an import of the package by anything else is left alone)
if sys.argv[:1] == ["-m"] and any(
        arg.startswith("hrp2_suspension.nodes.") and arg.rsplit(".", 1)[1] in _NODE_MODULES
        for arg in getattr(sys, "orig_argv", ())):
    from ..lifecycle import node_process_setup

    node_process_setup()
