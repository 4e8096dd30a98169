"""Validation cases of ``warpdld validate CASE``.

A case is a function ``case(device: str, quick: bool, **options) -> list[Row]``, registered with
``@register("name")`` in a module of this package listed in ``_CASE_MODULES``. ``quick`` selects the small
CPU-sized version; without it the case runs at the paper's resolution (meant for a GPU). Each Row is
one checked quantity; ``--json`` prints one per line.
"""
from __future__ import annotations

import dataclasses
import importlib
import math
from typing import Callable

_CASE_MODULES = ("neighbours", "fluid", "walls", "rbc", "cells")
_REGISTRY: dict[str, Callable] = {}


@dataclasses.dataclass
class Row:
    """One checked quantity. ``passed`` is computed by the case, usually |measured-expected| <= tolerance."""

    case: str
    quantity: str
    measured: float
    expected: float
    unit: str
    tolerance: float
    passed: bool
    extra: dict = dataclasses.field(default_factory=dict)

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in
             ("case", "quantity", "measured", "expected", "unit", "tolerance", "passed")}
        for k in ("measured", "expected", "tolerance"):
            v = d[k]
            d[k] = None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v
        d["passed"] = bool(d["passed"])
        d.update(self.extra)
        return d


def check(case: str, quantity: str, measured: float, expected: float, unit: str, tolerance: float,
          relative: bool = False, **extra) -> Row:
    """Row that passes when |measured - expected| <= tolerance (times |expected| if ``relative``)."""
    measured, expected = float(measured), float(expected)
    bound = tolerance * abs(expected) if relative else tolerance
    ok = math.isfinite(measured) and abs(measured - expected) <= bound
    if relative:
        extra.setdefault("tolerance_kind", "relative")
    return Row(case, quantity, measured, expected, unit, float(tolerance), ok, extra)


def register(name: str):
    def deco(fn):
        _REGISTRY[name] = fn
        return fn
    return deco


def _load_all():
    for mod in _CASE_MODULES:
        try:
            importlib.import_module(f"{__name__}.{mod}")
        except ModuleNotFoundError as e:  # a case module not written yet
            if e.name != f"{__name__}.{mod}":
                raise


def case_names() -> list[str]:
    _load_all()
    return sorted(_REGISTRY)


def get_case(name: str) -> Callable:
    _load_all()
    return _REGISTRY[name]
