"""The fixed set of networks a config or a model file may name, and a checked builder for them.

A model file (``prediflow.pt``) stores the config it was trained with. Passing that config to
Hydra's ``instantiate`` would let whoever wrote the file choose any importable callable
(``pathlib.Path.write_text``, ``builtins.open``, ...) and its arguments. So networks are never
built from a ``_target_`` string by import: the string is only a *name* looked up in
:data:`NETS`, a map written here, and the remaining keys must be plain values (``bool``, ``int``,
``float``, ``str``, ``None`` or lists of them) that the class's constructor declares. Anything
else is a :class:`ValueError` that names the key.

The names are the dotted paths the YAML files of ``conf/predictor`` and ``conf/refiner`` use as
``_target_``, so configs and model files written before the registry existed still load.
"""

from __future__ import annotations

import inspect
import types
import typing
from typing import Any

from torch import nn

from prediflow.models.predictors.dlow import DLow
from prediflow.models.predictors.humanmac import HumanMAC
from prediflow.models.predictors.swiftdiff import SwiftDiff
from prediflow.models.predictors.transfusion import TransFusion
from prediflow.models.refiners.deterministic import DeterministicRefiner
from prediflow.models.refiners.energy import EnergyRefiner
from prediflow.models.refiners.flow import FlowRefiner
from prediflow.models.refiners.gcn import GCNRefiner
from prediflow.models.refiners.meanflow import MeanFlowRefiner

#: Family -> {name -> class}. The only classes a config or model file can build.
NETS: dict[str, dict[str, type[nn.Module]]] = {
    "predictor": {
        "prediflow.models.predictors.swiftdiff.SwiftDiff": SwiftDiff,
        "prediflow.models.predictors.transfusion.TransFusion": TransFusion,
        "prediflow.models.predictors.humanmac.HumanMAC": HumanMAC,
        "prediflow.models.predictors.dlow.DLow": DLow,
    },
    "refiner": {
        "prediflow.models.refiners.flow.FlowRefiner": FlowRefiner,
        "prediflow.models.refiners.deterministic.DeterministicRefiner": DeterministicRefiner,
        "prediflow.models.refiners.gcn.GCNRefiner": GCNRefiner,
        "prediflow.models.refiners.meanflow.MeanFlowRefiner": MeanFlowRefiner,
        "prediflow.models.refiners.energy.EnergyRefiner": EnergyRefiner,
    },
}

_SCALARS = (bool, int, float, str, type(None))


def check_plain(value: Any, where: str) -> None:
    """Raise unless ``value`` is a scalar, or a list/tuple of scalars (no mappings, no objects).

    Args:
        value: a constructor argument read from a config or a model file.
        where: its dotted key, for the error message.

    Raises:
        ValueError: naming ``where`` and the offending type.
    """
    if isinstance(value, list | tuple):
        for i, item in enumerate(value):
            if not isinstance(item, _SCALARS):
                raise ValueError(
                    f"{where}[{i}] must be a plain value (bool, int, float, str, None), "
                    f"got {type(item).__name__}"
                )
        return
    if not isinstance(value, _SCALARS):
        raise ValueError(
            f"{where} must be a plain value (bool, int, float, str, None or a list of them), "
            f"got {type(value).__name__}: nested objects and _target_ entries are not allowed"
        )


def _accepts(hint: Any, value: Any) -> bool:
    """Whether ``value`` fits a simple annotation (unknown annotations accept everything)."""
    if hint is inspect.Parameter.empty or hint is Any:
        return True
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_accepts(h, value) for h in typing.get_args(hint))
    if hint is type(None) or hint is None:
        return value is None
    if hint is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint in (bool, str):
        return isinstance(value, hint)
    if origin in (list, tuple) or hint in (list, tuple):
        return isinstance(value, list | tuple)
    return True


def constructor_params(cls: type) -> dict[str, Any]:
    """Keyword parameters of ``cls.__init__`` with their (resolved, if possible) annotations."""
    sig = inspect.signature(cls.__init__)
    try:
        hints = typing.get_type_hints(cls.__init__)
    except Exception:  # an annotation that does not resolve: check names only
        hints = {}
    return {
        name: hints.get(name, inspect.Parameter.empty)
        for name, p in sig.parameters.items()
        if name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    }


def resolve_net(family: str, net_cfg: Any) -> tuple[type[nn.Module], dict[str, Any]]:
    """Look up a ``net`` config's class and check its keyword arguments, building nothing.

    Args:
        family: ``"predictor"`` or ``"refiner"``.
        net_cfg: mapping with ``_target_`` (a registered name) and the constructor's arguments.

    Returns:
        ``(cls, kwargs)`` with ``_target_`` removed.

    Raises:
        ValueError: unknown family or name, a Hydra special key (``_args_``, ``_partial_``,
            ...), a key the constructor does not declare, or a value that is not plain or does
            not fit the constructor's annotation.
    """
    if family not in NETS:
        raise ValueError(f"unknown network family {family!r}; known: {sorted(NETS)}")
    if not isinstance(net_cfg, dict):
        raise ValueError(f"{family}.net must be a mapping, got {type(net_cfg).__name__}")
    name = net_cfg.get("_target_")
    if not isinstance(name, str) or name not in NETS[family]:
        raise ValueError(
            f"{family}.net._target_={name!r} is not a registered {family} network; "
            f"known: {sorted(NETS[family])}"
        )
    cls = NETS[family][name]
    params = constructor_params(cls)
    kwargs: dict[str, Any] = {}
    for key, value in net_cfg.items():
        if key == "_target_":
            continue
        where = f"{family}.net.{key}"
        if not isinstance(key, str) or key.startswith("_"):
            raise ValueError(f"{where}: special key {key!r} is not allowed in a network config")
        if key not in params:
            raise ValueError(
                f"{where}: {cls.__name__} has no argument {key!r}; it takes {sorted(params)}"
            )
        check_plain(value, where)
        if not _accepts(params[key], value):
            raise ValueError(
                f"{where}={value!r} does not fit {cls.__name__}'s annotation {params[key]}"
            )
        kwargs[key] = value
    return cls, kwargs


def build_net(family: str, net_cfg: Any, **shapes: int | None) -> nn.Module:
    """Build a registered network from a (checked) config plus the data's shape arguments.

    Args:
        family: ``"predictor"`` or ``"refiner"``.
        net_cfg: the ``net`` mapping (see :func:`resolve_net`).
        **shapes: shape arguments from the data (``t_obs``, ``n_joints``, ...); they override
            nothing: a config that also sets one is refused.

    Returns:
        The constructed module.
    """
    cls, kwargs = resolve_net(family, net_cfg)
    clash = sorted(set(kwargs) & set(shapes))
    if clash:
        raise ValueError(f"{family}.net sets {clash}, which come from the data's shapes")
    return cls(**kwargs, **shapes)
