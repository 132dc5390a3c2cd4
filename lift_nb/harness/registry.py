"""The registry of tracking methods behind `lift track --method NAME` and `lift bench --methods ...`.

A module registers a method class with ``@register_method``. ``METHOD_PROVIDERS`` maps each
provider module to the names it registers; asking for a method imports only its provider, listing
imports them all. A provider that cannot be imported (an optional dependency missing) is skipped
with its error kept for `lift track --list`. To add a method, write a Method subclass in its own
module and add the module and the method's name to METHOD_PROVIDERS.

A *variant* is a registered name for a method with fixed options (``register_variant``): the
paper's ablations are ``lift-<ablation>`` rows of lift_nb.method.presets.ABLATIONS, not classes.

The default method is the first registered name in DEFAULT_PREFERENCE ("lift" once it exists).
"""

from __future__ import annotations

import importlib

from ..errors import LiftDataError
from .base import Method

# Provider module -> the method names it registers (declared, so that asking for one method imports
# only its provider: the peers must not pay for torch).
METHOD_PROVIDERS: dict[str, tuple[str, ...]] = {
    "lift_nb.peers": ("icp", "colored-icp", "rgbd-odometry", "cv-odometry"),
    "lift_nb.method.method": ("lift", "lift-no-online-training", "lift-no-sh-init", "lift-icp-only"),
}
DEFAULT_PREFERENCE = ("lift", "icp")

_METHODS: dict[str, type[Method]] = {}
_VARIANTS: dict[str, tuple[str, dict, str]] = {}  # name -> (base method, fixed options, help)
_IMPORTED: set[str] = set()
_FAILED: dict[str, str] = {}


def register_method(cls: type[Method]) -> type[Method]:
    """Class decorator: make `cls` available as `--method cls.name`."""
    if not cls.name:
        raise ValueError(f"{cls.__qualname__} has no name")
    if cls.name in _METHODS and _METHODS[cls.name] is not cls:
        raise ValueError(f"method name {cls.name!r} is taken by {_METHODS[cls.name].__qualname__}")
    _METHODS[cls.name] = cls
    return cls


def register_variant(name: str, base: str, fixed: dict, help_text: str) -> None:
    """Register `name` as method `base` with the options `fixed` (overridable by the caller's)."""
    if name in _METHODS or (name in _VARIANTS and _VARIANTS[name][0] != base):
        raise ValueError(f"method name {name!r} is taken")
    _VARIANTS[name] = (base, dict(fixed), help_text)


def variant_of(name: str) -> tuple[str, dict]:
    """(base method name, fixed options) of a registered name (itself and {} for a plain method)."""
    get_method(name)
    base, fixed, _help = _VARIANTS.get(name, (name, {}, ""))
    return base, fixed


def method_help(name: str) -> str:
    return _VARIANTS[name][2] if name in _VARIANTS else get_method(name).help


def _import(module: str) -> None:
    if module in _IMPORTED:
        return
    _IMPORTED.add(module)
    try:
        importlib.import_module(module)
    except ImportError as exc:  # an optional dependency is missing: the others still work
        _FAILED[module] = f"{type(exc).__name__}: {exc}"


def available_methods() -> dict[str, type[Method]]:
    """{name: class} of every registered method and variant (imports every provider)."""
    for module in METHOD_PROVIDERS:
        _import(module)
    every = {**_METHODS, **{v: _METHODS[b] for v, (b, _f, _h) in _VARIANTS.items() if b in _METHODS}}
    return dict(sorted(every.items()))


def unavailable_providers() -> dict[str, str]:
    available_methods()
    return dict(_FAILED)


def get_method(name: str) -> type[Method]:
    """The class behind a registered name (a variant's base class)."""
    if name not in _METHODS and name not in _VARIANTS:
        for module, names in METHOD_PROVIDERS.items():
            if name in names:
                _import(module)
    if name not in _METHODS and name not in _VARIANTS:
        methods = available_methods()
        if name not in methods:
            raise LiftDataError(f"unknown method {name!r}; available: {', '.join(methods) or 'none'}")
    return _METHODS[_VARIANTS[name][0]] if name in _VARIANTS else _METHODS[name]


def default_method() -> str:
    """The first method of DEFAULT_PREFERENCE that can be imported."""
    for name in DEFAULT_PREFERENCE:
        try:
            get_method(name)
            return name
        except LiftDataError:
            continue
    return next(iter(available_methods()))


def make_method(name: str, options: dict | None = None) -> Method:
    """An instance of method (or variant) `name` with options ({dotted path: value})."""
    cls = get_method(name)
    _base, fixed = variant_of(name)
    m = cls.from_options({**fixed, **(options or {})})
    m.name = name
    return m
