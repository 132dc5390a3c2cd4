"""Typed config trees: one validation rule, dotted overrides, a printable description.

Every configuration dataclass of the method derives from :class:`ConfigNode`. A node checks its own
fields in :meth:`ConfigNode.check` and :meth:`ConfigNode.validate` walks the tree, so a tree is valid
when every node is. Settings are changed by dotted path, from Python or from a command line::

    cfg = LiftConfig().with_overrides({"refine.views_per_step": 4})
    cfg = LiftConfig().with_overrides(parse_assignments(["refine.views_per_step=4"]))

Strings are converted by the field's annotation (``int``, ``float``, ``bool``, ``str``, ``X | None``,
``tuple[...]``); an unknown path is one error that lists the closest paths. Nothing here reads a
file or the environment: a tree is always passed in explicitly.

Why an in-house parser rather than tyro: the tree has about 150 leaves, and what users type is one
``--set path=value`` per change, the same string in every command and in notebooks. tyro would turn
each leaf into its own flag (150 flags per command, regenerated per method) and add a dependency for
what is ~200 lines of plain dataclass walking.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import inspect
import json
import re
import types
import typing
from typing import Any

from .errors import LiftDataError


class ConfigNode:
    """Base of every configuration dataclass (a mixin: subclasses are ``@dataclass``).

    A field whose name starts with "_" is runtime state (e.g. a loaded model's cache), not a
    setting: it is not listed, not serialised, and shared rather than copied by ``copy.deepcopy``.
    """

    def __deepcopy__(self, memo):
        out = copy.copy(self)
        memo[id(self)] = out
        for f in dataclasses.fields(self):
            if not f.name.startswith("_"):
                object.__setattr__(out, f.name, copy.deepcopy(getattr(self, f.name), memo))
        return out

    def check(self) -> None:
        """Raise LiftDataError when one of this node's own fields is invalid (children are checked by
        :meth:`validate`)."""

    SIGNED = ()  # not annotated: a class attribute, never a dataclass field
    """Numeric fields of this node that may be negative (every other number must be >= 0)."""

    def validate(self, _prefix: str = ""):
        """Check this node and, recursively, every child node; returns self.

        First the rule every setting shares: a number (int or float, alone or in a tuple) is finite
        and, unless the node names it in ``SIGNED`` (a disparity range, a position), not negative:
        rates, weights, ratios, counts and sizes have no sign, so a NaN, an infinity or a minus sign
        is a typing mistake (``--set gaussians.train.lr_means=nan`` would otherwise run). Then the
        node's own :meth:`check`.
        """
        for f in dataclasses.fields(self):
            if f.name.startswith("_"):
                continue
            value = getattr(self, f.name)
            if isinstance(value, ConfigNode):
                value.validate(f"{_prefix}{f.name}.")
            else:
                _check_sign(f"{_prefix}{f.name}", value, f.name in self.SIGNED)
        self.check()
        return self

    def to_dict(self) -> dict:
        """The tree as plain JSON-able values (tuples become lists, paths strings)."""
        return {f.name: _plain_value(getattr(self, f.name)) for f in _settings(self)}

    @classmethod
    def from_dict(cls, data: dict):
        """Rebuild a tree from :meth:`to_dict` output (missing keys keep their defaults)."""
        return cls().with_overrides(flatten_dict(data))

    def with_overrides(self, overrides: dict[str, Any] | None):
        """A validated copy with dotted-path overrides applied (values may be strings to parse)."""
        out = copy.deepcopy(self)
        if getattr(out, "_resolved", False):
            out._resolved = False  # changed settings must be resolved again (seeds, "auto" values)
        for path, value in (overrides or {}).items():
            set_path(out, path, value)
        return out.validate()

    def flat(self) -> dict[str, Any]:
        """{dotted path: value} of every leaf."""
        return {p: v for p, v, _t, _doc in walk(self)}


def _settings(node) -> list:
    return [f for f in dataclasses.fields(node) if not f.name.startswith("_")]


def _plain_value(v):
    if isinstance(v, ConfigNode):
        return v.to_dict()
    if isinstance(v, (tuple, list)):
        return [_plain_value(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _plain_value(x) for k, x in v.items()}
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    return str(v)


def flatten_dict(data: dict, prefix: str = "") -> dict:
    """{"a": {"b": 1}} → {"a.b": 1}; a None sub-tree stays one entry."""
    out = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten_dict(v, key + "."))
        else:
            out[key] = v
    return out


# --- field types and docs ---------------------------------------------------------------------------
def _hints(cls) -> dict:
    module = inspect.getmodule(cls)
    return typing.get_type_hints(cls, vars(module) if module else None)


def _optional_inner(tp):
    """(inner type, whether None is allowed) of an annotation."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        allows_none = len(args) < len(typing.get_args(tp))
        return (args[0] if len(args) == 1 else tp), allows_none
    return tp, False


def _node_class(tp):
    inner, _ = _optional_inner(tp)
    return inner if isinstance(inner, type) and issubclass(inner, ConfigNode) else None


_DOC_CACHE: dict[type, dict[str, str]] = {}


def field_docs(cls) -> dict[str, str]:
    """{field: one-line description} from the class docstring's ``Attributes:`` section, else from a
    trailing ``# comment`` on the field's line."""
    if cls in _DOC_CACHE:
        return _DOC_CACHE[cls]
    docs: dict[str, str] = {}
    text = inspect.getdoc(cls) or ""
    if "Attributes:" in text:
        body = text.split("Attributes:", 1)[1]
        current = None
        for line in body.splitlines():
            m = re.match(r"^    ([a-z_][a-z0-9_, ]*):\s*(.*)$", line)
            if m:
                names = [n.strip() for n in m.group(1).split(",")]
                current = names
                for n in names:
                    docs[n] = m.group(2).strip()
            elif line.startswith("        ") and current:
                for n in current:
                    docs[n] = (docs[n] + " " + line.strip()).strip()
            elif line.strip() and not line.startswith(" "):
                break
    try:
        src = inspect.getsource(cls)
    except (OSError, TypeError):
        src = ""
    for m in re.finditer(r"^\s+([a-z_][a-z0-9_]*)\s*:[^=\n]+=[^#\n]*#\s*(.+)$", src, re.M):
        docs.setdefault(m.group(1), m.group(2).strip())
    _DOC_CACHE[cls] = docs
    return docs


def walk(node: ConfigNode, prefix: str = ""):
    """Yield (dotted path, value, annotation, doc) for every leaf; an unset optional node is one leaf."""
    hints, docs = _hints(type(node)), field_docs(type(node))
    for f in _settings(node):
        value = getattr(node, f.name)
        path = prefix + f.name
        if isinstance(value, ConfigNode):
            yield from walk(value, path + ".")
        else:
            yield path, value, hints.get(f.name), docs.get(f.name, "")


# --- setting one path -------------------------------------------------------------------------------
def all_paths(node: ConfigNode) -> list[str]:
    """Every settable dotted path, optional sub-trees included even when unset."""
    out = []
    hints = _hints(type(node))
    for f in _settings(node):
        value = getattr(node, f.name)
        sub = value if isinstance(value, ConfigNode) else None
        cls = _node_class(hints.get(f.name))
        if sub is None and cls is not None:
            sub = cls()
        if sub is not None:
            out.extend(f"{f.name}.{p}" for p in all_paths(sub))
        if not isinstance(value, ConfigNode):
            out.append(f.name)
    return out


def _unknown(root: ConfigNode, path: str) -> LiftDataError:
    paths = all_paths(root)
    close = difflib.get_close_matches(path, paths, n=5, cutoff=0.5)
    leaf = path.rsplit(".", 1)[-1]
    close += [p for p in paths if p.endswith("." + leaf) and p not in close][:5]
    hint = f"; did you mean {', '.join(close)}?" if close else "; `lift config --show` lists every setting"
    return LiftDataError(f"unknown setting {path!r}{hint}")


def set_path(root: ConfigNode, path: str, value: Any) -> None:
    """Set one dotted path in place (strings are parsed by the field's type)."""
    parts = path.strip().split(".")
    node = root
    for i, name in enumerate(parts):
        names = {f.name for f in _settings(node)}
        if name not in names:
            raise _unknown(root, path)
        hint = _hints(type(node)).get(name)
        current = getattr(node, name)
        last = i == len(parts) - 1
        cls = _node_class(hint)
        if not last:
            if cls is None:
                raise _unknown(root, path)
            if current is None:
                current = cls()
                setattr(node, name, current)
            node = current
            continue
        if cls is not None and not (value is None or (isinstance(value, str) and value.lower() in ("none", "null"))):
            if isinstance(value, dict):
                sub = current if current is not None else cls()
                for k, v in flatten_dict(value).items():
                    set_path(sub, k, v)
                setattr(node, name, sub)
                return
            raise LiftDataError(f"{path!r} is a section, not a value; set one of its fields, e.g. "
                                f"{path}.{dataclasses.fields(cls)[0].name}=...")
        setattr(node, name, convert(value, hint, path))


_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


def convert(value: Any, tp, path: str = "value") -> Any:
    """`value` (a string from a command line, or a Python value) as annotation `tp`."""
    inner, allows_none = _optional_inner(tp)
    if value is None or (isinstance(value, str) and value.strip().lower() in ("none", "null")):
        if allows_none or tp is None:
            return None
        raise LiftDataError(f"{path} cannot be None")
    if tp is None or inner is Any:
        return value
    origin = typing.get_origin(inner)
    try:
        if inner is bool:
            if isinstance(value, bool):
                return value
            s = str(value).strip().lower()
            if s in _TRUE:
                return True
            if s in _FALSE:
                return False
            raise ValueError
        if inner is int:
            if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
                raise ValueError
            return int(value)
        if inner is float:
            if isinstance(value, bool):
                raise ValueError
            return float(value)
        if inner is str:
            return str(value)
        if origin is tuple or inner is tuple:
            items = value
            if isinstance(value, str):
                s = value.strip()
                items = json.loads(s) if s.startswith("[") else [v.strip() for v in s.strip("()").split(",") if v.strip()]
            args = typing.get_args(inner)
            if not args:  # a bare `tuple`: each item as JSON where it parses (numbers), else the string
                return tuple(_json_or_str(v) for v in items)
            if len(args) == 2 and args[1] is Ellipsis:
                return tuple(convert(v, args[0], path) for v in items)
            if args and len(args) != len(items):
                raise LiftDataError(f"{path} takes {len(args)} values, got {len(items)}: {value!r}")
            return tuple(convert(v, a, path) for v, a in zip(items, args)) if args else tuple(items)
    except (ValueError, TypeError, json.JSONDecodeError):
        raise LiftDataError(f"{path} must be {_type_name(tp)}, got {value!r}") from None
    return value


def _json_or_str(v):
    if not isinstance(v, str):
        return v
    try:
        return json.loads(v)
    except json.JSONDecodeError:
        return v


def _type_name(tp) -> str:
    inner, allows_none = _optional_inner(tp)
    name = getattr(inner, "__name__", None) or str(inner).replace("typing.", "")
    if typing.get_origin(inner) is tuple:
        name = str(inner).replace("typing.", "")
    return f"{name} or None" if allows_none else name


def parse_assignments(items: list[str] | None) -> dict[str, str]:
    """["refine.steps=5", "segment.prompt=a mug"] → {"refine.steps": "5", ...} (values stay strings)."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise LiftDataError(f"--set expects PATH=VALUE (e.g. refine.views_per_step=4), got {item!r}")
        k, v = item.split("=", 1)
        if not k.strip():
            raise LiftDataError(f"--set expects PATH=VALUE, got {item!r}")
        out[k.strip().replace("-", "_")] = v
    return out


def describe(node: ConfigNode, width: int = 100) -> str:
    """The tree as text: one line per leaf, ``path = value  # doc`` (docs cut to one line)."""
    rows = list(walk(node))
    pad = min(max((len(f"{p} = {json.dumps(_plain(v))}") for p, v, _t, _d in rows), default=0), 56)
    lines = []
    for p, v, t, d in rows:
        left = f"{p} = {json.dumps(_plain(v))}"
        doc = d if len(d) <= width - pad - 4 else d[: max(width - pad - 7, 20)].rstrip() + "..."
        lines.append(f"{left:<{pad}}  # {doc}" if doc else left)
    return "\n".join(lines)


def _plain(v):
    return _plain_value(v)


def resolve_seeds(node: ConfigNode, seed: int) -> None:
    """Fill every ``seed`` field left None (meaning "the root's seed") below `node`, in place."""
    for f in dataclasses.fields(node):
        value = getattr(node, f.name)
        if isinstance(value, ConfigNode):
            resolve_seeds(value, seed)
        elif f.name == "seed" and value is None:
            setattr(node, f.name, int(seed))


def seed_of(value: int | None) -> int:
    """A node's seed where None (unresolved: used outside a tree) means 0."""
    return 0 if value is None else int(value)


def check_range_pair(name: str, pair) -> None:
    """The shared check of a (min, max) setting such as a disparity range: finite, min <= max (None passes)."""
    if pair is None:
        return
    lo, hi = pair
    if not (_finite(lo) and _finite(hi) and lo <= hi):
        raise LiftDataError(f"{name} must be finite (min, max) with min <= max, got {pair}")


def check_number(name: str, value, positive: bool = True) -> None:
    """The shared check of a rate, weight or ratio: finite and > 0 (positive) or >= 0."""
    ok = _finite(value) and (value > 0 if positive else value >= 0)
    if not ok:
        raise LiftDataError(f"{name} must be a finite number {'>' if positive else '>='} 0, got {value}")


def _check_sign(name: str, value, signed: bool) -> None:
    """The shared rule of ConfigNode.validate for a number or a tuple of numbers."""
    for v in value if isinstance(value, (tuple, list)) else (value,):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        if not _finite(v):
            raise LiftDataError(f"{name} must be a finite number, got {value}")
        if v < 0 and not signed:
            raise LiftDataError(f"{name} must not be negative, got {value}")


def _finite(v) -> bool:
    try:
        return abs(float(v)) != float("inf") and float(v) == float(v)
    except (TypeError, ValueError):
        return False


def one_of(name: str, value, allowed) -> None:
    """The shared check: `value` must be one of `allowed`."""
    if value not in allowed:
        raise LiftDataError(f"{name} must be one of {tuple(allowed)}, got {value!r}")


__all__ = ["ConfigNode", "parse_assignments", "describe", "walk", "set_path", "convert", "all_paths",
           "resolve_seeds", "seed_of", "one_of", "flatten_dict", "field_docs"]
