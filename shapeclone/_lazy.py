"""Deferred imports (as scikit-image's ``lazy_loader``): ``trimesh = module("trimesh")`` or
``cKDTree = attribute("scipy.spatial", "cKDTree")`` at the top of a module import nothing until
first use, so that ``import shapeclone``, ``shapeclone --help`` and ``shapeclone plugins`` start at once.
Not ``lazy_loader.load`` itself: it imports a submodule's parent package at once (``scipy`` for
``scipy.sparse``) and has no deferred ``from module import name``."""

from __future__ import annotations

from importlib import import_module
from typing import Any


class _Deferred:
    __slots__ = ("_module", "_attr", "_target")

    def __init__(self, module: str, attr: str | None = None) -> None:
        object.__setattr__(self, "_module", module)
        object.__setattr__(self, "_attr", attr)
        object.__setattr__(self, "_target", None)

    def _resolve(self) -> Any:
        target = object.__getattribute__(self, "_target")
        if target is None:
            target = import_module(object.__getattribute__(self, "_module"))
            attr = object.__getattribute__(self, "_attr")
            if attr is not None:
                target = getattr(target, attr)
            object.__setattr__(self, "_target", target)
        return target

    def __getattr__(self, name: str) -> Any:
        return getattr(self._resolve(), name)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self._resolve()(*args, **kwargs)

    def __repr__(self) -> str:
        attr = object.__getattribute__(self, "_attr")
        return f"<deferred {object.__getattribute__(self, '_module')}{'.' + attr if attr else ''}>"


def module(name: str) -> Any:
    """A stand-in for ``import name`` that imports it on first attribute access."""
    return _Deferred(name)


def attribute(module_name: str, name: str) -> Any:
    """A stand-in for ``from module_name import name`` (a class or function: called or its attributes read)."""
    return _Deferred(module_name, name)
