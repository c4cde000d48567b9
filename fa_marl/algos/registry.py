"""Registries of robot and person policies, by name.

A name is resolved, in order, as:

1. a registered name (``heuristic``, ``hinn``, ...). Built-in policies that live in heavier
   modules are listed in ``builtin_modules`` by name (``{"td3": "fa_marl.algos.td3.policy"}``)
   and that module is imported only when one of its names is asked for, so that building a
   ``heuristic`` does not import torch;
2. an entry point of the registry's group (``fa_marl.policies`` for robots,
   ``fa_marl.people`` for people), so an installed package can add policies::

       [project.entry-points."fa_marl.policies"]
       my-policy = "my_package.module:MyPolicy"

3. ``module:Class``, any importable class (``--policy my_module:MyPolicy``).

Constructor arguments are checked against the class's signature before any work starts: an
unknown name lists the accepted ones, a number that is NaN or infinite, or a value of the
wrong kind for a numeric argument, is refused (``PolicyArgumentError``).
"""

from __future__ import annotations

import importlib
import inspect
import math
import os
import sys
from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any

from fa_marl.common.files import file_sha256


class PolicyArgumentError(ValueError):
    """A policy argument that the policy does not accept; the message names it."""


class Registry:
    """Classes by name for one side (robot or person)."""

    def __init__(self, kind: str, group: str, builtin_modules: dict[str, str]) -> None:
        self.kind = kind  #: "policy" or "person policy", for messages
        self.group = group  #: the entry-point group
        self.builtin_modules = builtin_modules  #: name -> the module that registers it
        self._classes: dict[str, type] = {}

    def register(self, name: str) -> Callable[[type], type]:
        """Class decorator: make ``cls`` constructible as ``make(name, config, ...)``."""

        def decorate(cls: type) -> type:
            self.add(name, cls)
            return cls

        return decorate

    def add(self, name: str, cls: type) -> None:
        if name in self._classes and self._classes[name] is not cls:
            raise ValueError(f"a {self.kind} named {name!r} is already registered")
        if "name" not in cls.__dict__:
            cls.name = name
        self._classes[name] = cls

    def names(self) -> list[str]:
        """Every registered and built-in name (without importing the built-in modules)."""
        return sorted(set(self._classes) | set(self.builtin_modules))

    def resolve(self, name: str) -> type:
        """The class for ``name`` (registered, entry point, or ``module:Class``)."""
        if name not in self._classes and name in self.builtin_modules:
            importlib.import_module(self.builtin_modules[name])
        if name in self._classes:
            return self._classes[name]
        for ep in entry_points(group=self.group):
            if ep.name == name:
                cls = ep.load()
                self.add(name, cls)
                return cls
        if ":" in name:
            return self._import_class(name)
        raise KeyError(
            f"unknown {self.kind} {name!r}; known: {', '.join(self.names())} "
            "(or MODULE:CLASS for your own)"
        )

    def make(self, name: str, config: Any, **kwargs: Any) -> Any:
        cls = self.resolve(name)
        check_arguments(cls, kwargs, name)
        return cls(config, **kwargs)

    def _import_class(self, spec: str) -> type:
        """``module:Class``; like ``python -m``, the current folder is searched too (a console
        script such as ``fa-marl`` does not put it on ``sys.path``; spawn workers inherit it)."""
        module_name, _, attr = spec.partition(":")
        if os.getcwd() not in sys.path:
            sys.path.append(os.getcwd())
        try:
            module = importlib.import_module(module_name)
        except ImportError as err:
            raise KeyError(f"{self.kind} {spec!r}: cannot import {module_name!r} ({err})") from None
        cls = getattr(module, attr, None)
        if not isinstance(cls, type):
            raise KeyError(f"{self.kind} {spec!r}: {module_name} has no class {attr!r}")
        return cls


def arguments(cls: type) -> list[inspect.Parameter]:
    """The keyword arguments a policy class accepts after ``config``."""
    params = list(inspect.signature(cls.__init__).parameters.values())[2:]  # self, config
    return [p for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]


def describe_arguments(cls: type) -> str:
    """A help text: the class's docstring and its arguments with their defaults."""
    lines = [f"{getattr(cls, 'name', cls.__name__)} ({cls.__module__}:{cls.__qualname__})"]
    lines += ["", inspect.cleandoc(cls.__doc__ or "(no description)"), "", "arguments:"]
    params = arguments(cls)
    for p in params:
        default = "required" if p.default is p.empty else f"default {p.default!r}"
        kind = f" ({p.annotation})" if p.annotation is not p.empty else ""
        lines.append(f"  {p.name}{kind}: {default}")
    if not params:
        lines.append("  (none)")
    return "\n".join(lines)


def check_arguments(cls: type, kwargs: dict[str, Any], name: str) -> None:
    """Refuse unknown arguments, NaN or infinite numbers, and non-numbers for numeric ones."""
    params = {p.name: p for p in arguments(cls)}
    accepts_any = any(
        p.kind is p.VAR_KEYWORD for p in inspect.signature(cls.__init__).parameters.values()
    )
    for key, value in kwargs.items():
        if key not in params:
            if accepts_any:
                continue
            accepted = ", ".join(params) or "none"
            raise PolicyArgumentError(f"{name} has no argument {key!r}; it accepts: {accepted}")
        if isinstance(value, float) and not math.isfinite(value):
            raise PolicyArgumentError(f"{name} argument {key}={value}: must be a finite number")
        annotation = str(params[key].annotation)
        numeric = any(t in annotation for t in ("float", "int")) and not any(
            t in annotation for t in ("str", "Any", "object")
        )
        is_number = isinstance(value, int | float) and not isinstance(value, bool)
        if numeric and not is_number and not (value is None and "None" in annotation):
            raise PolicyArgumentError(f"{name} argument {key}={value!r}: expects a number")


def source_info(cls: type) -> dict[str, Any]:
    """What identifies a policy's code: ``module:Class``, its file and the file's SHA-256."""
    out: dict[str, Any] = {"class": f"{cls.__module__}:{cls.__qualname__}"}
    try:
        path = inspect.getsourcefile(cls)
    except TypeError:
        path = None
    if path:
        out["file"] = path
        out["sha256"] = file_sha256(path)
    return out
