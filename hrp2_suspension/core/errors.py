"""The project's exception family: one base, a domain error per kind of problem.

Each message names what was wrong (the parameter, the scenario option, the topic, the bag file,
the joint). The command line maps :class:`Hrp2Error` to exit code 2 with its message; the nodes
exit 2 on a configuration error and 1 on anything else. The domain errors also derive from the
builtin they refine (``ValueError`` for bad values, ``RuntimeError`` for failures of a run), so
code that expects those still catches them.
"""

from __future__ import annotations


class Hrp2Error(Exception):
    """Base of every error this package raises on purpose."""


class ParameterError(Hrp2Error, ValueError):
    """A parameter value, name or file that cannot be used, or settings that cannot run
    together (periods that do not divide). The message starts with ``<node>.<parameter>:``
    (``<node>:`` for a node as a whole, the file name for a file that cannot be parsed)."""


class ScenarioError(Hrp2Error, ValueError):
    """A scenario, its options or an injected fault that cannot be run as asked."""


class MessageError(Hrp2Error, ValueError):
    """A message that cannot be converted (wrong names or lengths, non-finite values...)."""


class BagError(Hrp2Error, RuntimeError):
    """A bag file that cannot be read or written (missing, truncated, corrupt, incomplete)."""


class PhysicsError(Hrp2Error, RuntimeError):
    """The simulation diverged or produced non-finite state."""


class ModelError(Hrp2Error, ValueError):
    """A request the robot model cannot meet: a leg target out of reach, a wrong joint count,
    an estimate or servo input of the wrong shape."""


class GraphError(Hrp2Error, RuntimeError):
    """A node process died, the graph never connected, or the run did not finish."""


class ReleaseRefused(Hrp2Error, RuntimeError):
    """An operator's release that cannot be granted now (the robot not at rest after a stop,
    or an error flag still raised); the message says why."""
