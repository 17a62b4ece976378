"""Lazy public names of a wing: what other wings may import, loaded on first use.

Every wing (``core``, ``motion``, ``verify``, ``execution``, ``experiments``,
``io``) names its public API in its ``__init__.py`` as a table of
``name -> submodule``; the submodule is imported when the name is first used,
so ``from smores_cli.core import Face`` does not pull in scipy, and
``smores --help`` stays cheap.  Other wings import only these names
(``tests/test_layers.py`` checks it); the wing's modules are its own.
"""

from __future__ import annotations

import importlib
import sys

__all__ = ["lazy_exports"]


def lazy_exports(package: str, names: dict, modules: tuple = ()):
    """Module ``__getattr__`` and ``__dir__`` serving ``names`` of ``package`` lazily (PEP 562).

    Parameters
    ----------
    package : str
        The wing's dotted name (its ``__name__``).
    names : dict
        ``public name -> submodule`` (relative to ``package``, dotted) that defines it.
    modules : tuple of str
        Submodules that are public as modules (``from smores_cli.io import documents``).

    Returns
    -------
    tuple
        ``(__getattr__, __dir__)`` for the package's namespace.
    """

    def __getattr__(name: str):
        if name in modules:
            return importlib.import_module(f"{package}.{name}")
        where = names.get(name)
        if where is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{where}"), name)
        setattr(sys.modules[package], name, value)  # the next look-up is a plain attribute
        return value

    def __dir__():
        return sorted(set(names) | set(modules))

    return __getattr__, __dir__
