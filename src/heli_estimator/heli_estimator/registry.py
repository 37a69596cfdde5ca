"""Estimator registry and settings: ``estimator.type`` picks the implementation, each has its own block.

Implementations are found by entry points (group ``heli_rig.estimators``, heli_msgs_py.plugins): a
distribution outside this repository adds one with no edit here. Parameter names (the estimator
node's ROS parameters, the batch API's ``config`` keys, config/*.yaml): ``estimator.type`` (a
registered name), the role-independent ``CommonConfig`` fields at the top level
(``alignment_samples``, ``reference_frame``, ...), and ``<type>.<field>`` for each implementation's
block (``eskf.gyro_std``, ``cekf.q0``, ``triad_only.accel_gate``, ``gyro_only.eta_u``). Every block is
declared, so a live switch of ``estimator.type`` (a new alignment) finds its settings.

The flat names of the single config before issue 13 (``mode``, ``accel_gate``, ``gyro_std``, ...)
are rejected everywhere (node, batch API, profiles) with a reason naming the new key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from heli_estimator.base import CommonConfig, ConfigBlock
from heli_estimator.interface import Estimator
from heli_msgs_py import plugins
from heli_msgs_py.param_tree import flatten
from heli_msgs_py.spec import Spec, one_of

TYPE_PARAM = "estimator.type"
DEFAULT_TYPE = "eskf"
COMMON_FIELDS = tuple(f.name for f in fields(CommonConfig))
NODE_ONLY_PARAMS = frozenset({"mag_wait", "diagnostics_period", "frame_id", "stamp_window"})


def types() -> tuple[str, ...]:
    """The registered estimator.type names (entry-point group heli_rig.estimators), eskf first."""
    return plugins.names(plugins.ESTIMATORS, first=DEFAULT_TYPE)


def estimator_class(name: str) -> Any:
    """The class registered as ``name`` (plugins.PluginError, a ValueError, naming the known types otherwise)."""
    return plugins.load(plugins.ESTIMATORS, name)


def registry() -> dict[str, Any]:
    """estimator.type -> implementation class (``default_config()`` gives its block, ``specs()`` its parameters)."""
    return {t: estimator_class(t) for t in types()}


def block_fields(type_name: str) -> tuple[str, ...]:
    return tuple(f.name for f in fields(estimator_class(type_name).default_config()))


def specs() -> list[Spec]:
    """Every estimator parameter: estimator.type, the common block, every registered type's block."""
    # the role's type is in the start-up set (docs/INTERFACES.md): a switch mid-run would restart
    # the estimate from a new alignment under a loop in flight
    out = [Spec(TYPE_PARAM, DEFAULT_TYPE, f"estimator implementation, one of {list(types())} (set at start-up: read-only at run "
                "time; entry-point group heli_rig.estimators)", one_of(*types()), read_only=True)]
    out += CommonConfig.specs()
    for cls in registry().values():
        out += cls.specs()
    return out


def legacy_names() -> dict[str, list[str]]:
    """Flat name before issue 13 -> the new parameter names it maps to."""
    out: dict[str, list[str]] = {"mode": [TYPE_PARAM]}
    for t in types():
        for f in block_fields(t):
            out.setdefault(f, []).append(f"{t}.{f}")
    return out


LEGACY = legacy_names()


def legacy_error(name: str) -> str:
    new = LEGACY[name]
    return (f"parameter {name!r} was renamed (issue 13: one config block per estimator): use "
            + " or ".join(repr(n) for n in new))


@dataclass
class EstimatorSettings:
    """``estimator.type``, the common config and every implementation's block."""

    type: str = DEFAULT_TYPE
    common: CommonConfig = field(default_factory=CommonConfig)
    blocks: dict[str, ConfigBlock] = field(default_factory=lambda: {t: c.default_config() for t, c in registry().items()})

    @property
    def block(self) -> Any:
        """The config block of the selected implementation."""
        return self.blocks[self.type]

    def to_params(self) -> dict[str, Any]:
        """Flat parameter name -> value (lists for tuples)."""
        out: dict[str, Any] = {TYPE_PARAM: self.type, **self.common.to_dict()}
        for t, b in self.blocks.items():
            out.update({f"{t}.{k}": v for k, v in b.to_dict().items()})
        return out

    @classmethod
    def from_params(cls, values: Mapping[str, Any]) -> EstimatorSettings:
        """From flat parameter names (defaults for the rest); ValueError with the reason if unusable
        (a flat name of before issue 13: the reason names the new one)."""
        d = dict(values)
        for k in d:
            if k in LEGACY and k not in COMMON_FIELDS:
                raise ValueError(legacy_error(k))
        t = d.pop(TYPE_PARAM, DEFAULT_TYPE)
        reg = registry()
        if t not in reg:
            raise ValueError(f"{TYPE_PARAM} must be one of {list(reg)}, got {t!r}")
        common = {k: d.pop(k) for k in list(d) if k in COMMON_FIELDS}
        per: dict[str, dict[str, Any]] = {n: {} for n in reg}
        for k in list(d):
            prefix, _, name = k.partition(".")
            if prefix in per and name in block_fields(prefix):
                per[prefix][name] = d.pop(k)
        if d:
            raise ValueError(f"unknown estimator parameter(s) {sorted(d)}")
        blocks: dict[str, ConfigBlock] = {}
        for n, kw in per.items():
            try:
                blocks[n] = type(reg[n].default_config()).from_dict(kw)
            except (TypeError, ValueError) as e:  # the reason starts with the field name
                raise ValueError(f"{n}.{e}") from None
        return cls(t, CommonConfig.from_dict(common), blocks)


def make_estimator(settings: EstimatorSettings | Mapping[str, Any] | None = None) -> Estimator:
    """A new estimator of ``settings.type`` (a mapping is read by EstimatorSettings.from_params)."""
    s = settings if isinstance(settings, EstimatorSettings) else EstimatorSettings.from_params(settings or {})
    return estimator_class(s.type)(s.common, s.block)


def load_profile(path: str) -> EstimatorSettings:
    """EstimatorSettings from a ``/**: ros__parameters:`` YAML file (node-only keys ignored)."""
    import yaml

    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f) or {}
    block = next(iter(data.values())) if data else {}
    values = flatten(block.get("ros__parameters", {}))
    return EstimatorSettings.from_params({k: v for k, v in values.items() if k not in NODE_ONLY_PARAMS})


if __name__ == "__main__":  # python -m heli_estimator.registry: every estimator parameter (node-only ones: the node's)
    from heli_msgs_py.spec import describe

    print(describe(specs()))
