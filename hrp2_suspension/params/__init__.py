"""Every node's parameters: the declarative table (:mod:`.table`), what one declaration is
(:mod:`.declaration`), the machinery that loads and checks them (:mod:`.loading`) and the
documents made from the table (:mod:`.docs`)."""

from ..core.errors import ParameterError
from .declaration import Kind, ParamSpec
from .loading import (
    check_periods,
    config_file,
    defaults,
    flatten,
    gait_defaults_from_config,
    load_config,
    load_yaml,
    model_timestep,
    noise_from_config,
    param_spec,
    robot_settings,
    robot_values,
    settings_from_config,
    validate,
    with_node_values,
)
from .table import DECLARED_PARAMS, GAIT_FIELDS, MODES, NODE_PARAMS, NODES, WIRING_PARAMS

__all__ = [
    "DECLARED_PARAMS", "GAIT_FIELDS", "MODES", "NODES", "NODE_PARAMS", "WIRING_PARAMS", "Kind",
    "ParamSpec", "ParameterError", "check_periods",
    "config_file", "defaults", "flatten", "gait_defaults_from_config", "load_config", "load_yaml",
    "model_timestep", "noise_from_config", "param_spec", "robot_settings", "robot_values",
    "settings_from_config", "validate",
    "with_node_values",
]
