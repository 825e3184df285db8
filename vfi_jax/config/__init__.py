"""The YAML layer: configuration files → validated Python values (``configs/``).

This package's ``__init__`` is the ground floor of the import graph: it re-exports the
schema names of :mod:`vfi_jax.config.schema` only (``ConfigError``, the validator types,
``load_yaml``, ``validate``, ``load``, ``packaged``), so any module may use them. The loaders
sit high in the graph and are imported by their own paths, never from here:

- :mod:`vfi_jax.config.robot`: robot YAML → ``Robot`` (``load_robot``, ``DEFAULT_ROBOT``);
- :mod:`vfi_jax.config.planner`: planner YAML → ``PostureParams`` (``load_posture_params``);
- :mod:`vfi_jax.config.scenario`: scenario YAML → ``Scenario`` (``load_scenario``).
"""

from vfi_jax.config.schema import (
    Array,
    Bool,
    ConfigError,
    Field,
    Float,
    Int,
    List,
    Nullable,
    Record,
    Str,
    Table,
    Vector,
    load,
    load_yaml,
    packaged,
    validate,
)

__all__ = [
    "Array",
    "Bool",
    "ConfigError",
    "Field",
    "Float",
    "Int",
    "List",
    "Nullable",
    "Record",
    "Str",
    "Table",
    "Vector",
    "load",
    "load_yaml",
    "packaged",
    "validate",
]
