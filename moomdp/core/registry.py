"""The registry of domains, by name (public as :mod:`moomdp.domains`).

The built-in domains, in :mod:`moomdp.domains`, are named here by module and class
and imported on the first lookup, so the core depends on no domain. Another package
adds its own through the ``moomdp.domains`` entry-point group, each entry naming a
:class:`~moomdp.core.domain.Domain` subclass, e.g. in its ``pyproject.toml``::

    [project.entry-points."moomdp.domains"]
    warehouse = "my_package.warehouse:Warehouse"

Every command then takes ``--domain warehouse``, with the class's ``Params`` fields as
``--domain-arg KEY=VALUE``.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import logging
import typing
from collections.abc import Mapping
from importlib.metadata import entry_points
from typing import Any

from moomdp.core.algorithms import ALGORITHMS, unsupported
from moomdp.core.domain import Domain

BUILT_IN = (
    "moomdp.domains.goldmine:GoldmineDomain",
    "moomdp.domains.climbing:ClimbingGame",
    "moomdp.domains.pursuit:Pursuit",
    "moomdp.domains.predator_prey:PredatorPrey",
)
ENTRY_POINTS = "moomdp.domains"
_registry: dict[str, type[Domain]] = {}
_loaded = False
log = logging.getLogger("moomdp.domains")


class DomainError(ValueError):
    """An unknown domain, or parameters it does not take; the message says which."""


def register(cls: type[Domain]) -> type[Domain]:
    """Add ``cls`` under ``cls.name`` (usable as a class decorator)."""
    if not (isinstance(cls, type) and issubclass(cls, Domain)):
        raise TypeError(f"{cls!r} is not a Domain subclass")
    if not dataclasses.is_dataclass(cls.Params):
        raise TypeError(f"{cls.__name__}.Params is not a dataclass")
    _registry[cls.name] = cls
    return cls


def _load_entry_points() -> None:
    """The built-in domains, then the plug-ins' (once)."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    for spec in BUILT_IN:
        module, _, name = spec.partition(":")
        cls = getattr(importlib.import_module(module), name)
        _registry.setdefault(cls.name, cls)  # one registered earlier under its name stays
    for point in entry_points(group=ENTRY_POINTS):
        try:
            register(point.load())
        except Exception as exc:  # a broken plug-in must not take the built-in domains down
            log.warning("domain %s from %s not loaded: %s", point.name, point.value, exc)


def names() -> list[str]:
    """Every registered domain's name."""
    _load_entry_points()
    return sorted(_registry)


def get(name: str) -> type[Domain]:
    """The domain class registered as ``name``.

    Raises:
        DomainError: no domain has that name.
    """
    _load_entry_points()
    if name not in _registry:
        raise DomainError(f"unknown domain {name!r} (registered: {', '.join(names())})")
    return _registry[name]


def params(name: str, args: Mapping[str, Any]) -> Any:
    """The ``Params`` of domain ``name`` from ``args``: values of the fields' types, or
    strings as a command line gives them; unnamed fields take their defaults.

    Raises:
        DomainError: an unknown domain or parameter, a value of the wrong type, or one
            the domain refuses.
    """
    cls = get(name).Params
    fields = {f.name: f for f in dataclasses.fields(cls)}
    types = typing.get_type_hints(cls)
    values = {}
    for key, value in args.items():
        if key not in fields:
            known = ", ".join(fields) or "none"
            raise DomainError(f"domain {name} has no parameter {key!r} (its parameters: {known})")
        values[key] = _convert(name, key, value, types[key])
    try:
        return cls(**values)
    except ValueError as exc:
        raise DomainError(f"domain {name}: {exc}") from None


def _convert(domain: str, key: str, value: Any, want: type) -> Any:
    if isinstance(value, str) and want is not str:
        try:
            if want is bool:
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError
                return value.lower() in ("true", "1")
            return want(value)
        except ValueError:
            raise DomainError(f"domain {domain}: {key} must be {want.__name__}, not {value!r}") from None
    ok = isinstance(value, want) and not (isinstance(value, bool) and want is not bool)
    if want is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if not ok:
        raise DomainError(f"domain {domain}: {key} must be {want.__name__}, not {value!r}")
    return value


def make(name: str, args: Mapping[str, Any], gamma: float) -> Domain:
    """Domain ``name`` built with parameters ``args`` (see :func:`params`)."""
    return get(name)(params(name, args), gamma)


def parameter_docs(cls: type) -> dict[str, str]:
    """The one-line docstring under each field of a ``Params`` dataclass."""
    try:
        tree = ast.parse(inspect.getsource(cls))
    except (OSError, TypeError, SyntaxError):
        return {}
    docs, body = {}, tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    for field, doc in zip(body, body[1:]):
        if (
            isinstance(field, ast.AnnAssign)
            and isinstance(field.target, ast.Name)
            and isinstance(doc, ast.Expr)
            and isinstance(doc.value, ast.Constant)
            and isinstance(doc.value.value, str)
        ):
            docs[field.target.id] = " ".join(doc.value.value.split())
    return docs


def describe(name: str) -> list[str]:
    """What ``moomdp domains`` prints of domain ``name``: its summary, parameters,
    agents and learners, with the default parameters."""
    cls = get(name)
    domain = make(name, {}, 0.9)
    summary = (inspect.getdoc(cls) or "").split("\n")[0]
    docs = parameter_docs(cls.Params)
    lines = [f"{name}: {summary}"]
    for f in dataclasses.fields(cls.Params):
        lines.append(f"  --domain-arg {f.name}={f.default}  {docs.get(f.name, '')}".rstrip())
    agents = ", ".join(f"{a.id} ({len(a.actions)} actions)" for a in domain.agents)
    lines.append(f"  agents: {agents}")
    lines.append(f"  learners: {', '.join(a for a in ALGORITHMS if not unsupported(a, domain))}")
    return lines
