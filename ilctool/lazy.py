"""Lazy package attributes (PEP 562): a name is imported from its module on first access.

What ``ilctool``, ``ilctool.sim`` and ``ilctool.sim.quad`` do in their module ``__getattr__``, so
that importing a package stays light (``ilctool --help`` imports no numerical library).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

__all__ = ["lazy_attribute"]


def lazy_attribute(package: str, modules: Mapping[str, str], name: str) -> Any:
    """The attribute ``name`` of package ``package``, imported from ``modules[name]``.

    Parameters
    ----------
    package : str
        Dotted name of the package (for the error message).
    modules : mapping of str to str
        Each lazy name and the dotted name of the module that defines it.
    name : str
        The attribute asked for.

    Raises
    ------
    AttributeError
        ``name`` is not one of ``modules`` (as for any missing module attribute).
    """
    module = modules.get(name)
    if module is None:
        raise AttributeError(f"module {package!r} has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
