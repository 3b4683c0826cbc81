"""Every node's parameters: the declarative table (:mod:`.table`), what one declaration is
(:mod:`.declaration`) and the machinery that loads and checks them (:mod:`.loading`)."""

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
    settings_from_config,
    validate,
    with_node_values,
)
from .table import GAIT_FIELDS, NODE_PARAMS, NODES

__all__ = [
    "GAIT_FIELDS", "NODES", "NODE_PARAMS", "Kind", "ParamSpec", "ParameterError", "check_periods",
    "config_file", "defaults", "flatten", "gait_defaults_from_config", "load_config", "load_yaml",
    "model_timestep", "noise_from_config", "param_spec", "settings_from_config", "validate",
    "with_node_values",
]
