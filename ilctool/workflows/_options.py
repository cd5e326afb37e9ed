"""Keyword arguments of a workflow function checked into its frozen options dataclass.

A library function takes its options as one frozen dataclass (``options=...``) and, for the
notebook user, as keyword arguments that override its fields: an unknown name is the
``TypeError`` Python gives for any function, a value of the wrong type or outside its range
the error of the dataclass's own checks (each naming the field).
"""

from __future__ import annotations

import dataclasses
import numbers
import os
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

__all__ = ["merged", "check_int", "check_names", "check_path"]

T = TypeVar("T")


def merged(cls: type[T], options: T | None, changes: Mapping[str, Any], caller: str) -> T:
    """``options`` (default ``cls()``) with the fields named in ``changes`` replaced.

    Raises
    ------
    TypeError
        A name of ``changes`` that is no field of ``cls`` (``caller() got an unexpected
        keyword argument 'name'``), or ``options`` not a ``cls``.
    """
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for name in changes:
        if name not in names:
            raise TypeError(f"{caller}() got an unexpected keyword argument {name!r}")
    base = cls() if options is None else options
    if not isinstance(base, cls):
        raise TypeError(f"{caller}(): options must be {cls.__name__}, got "
                        f"{type(base).__name__}")
    return dataclasses.replace(base, **changes) if changes else base  # type: ignore[type-var]


def check_int(owner: object, name: str, minimum: int) -> None:
    """Field ``name`` of the frozen ``owner`` must be an integer >= ``minimum``: stored as an
    ``int`` (a numpy integer or a whole float is accepted).

    Raises
    ------
    TypeError
        Not an integer (a bool is none).
    ValueError
        Below ``minimum``.
    """
    value: Any = getattr(owner, name)
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
            float(value) != int(float(value)):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    object.__setattr__(owner, name, int(float(value)))


def check_names(owner: object, name: str) -> None:
    """Field ``name`` of the frozen ``owner`` must be strings (a sequence or set of them, not
    one string): stored as a tuple.

    Raises
    ------
    TypeError
        A string, or not a sequence of strings.
    """
    value = getattr(owner, name)
    if isinstance(value, str | bytes | Mapping) or not isinstance(value, Iterable):
        raise TypeError(f"{name} must be a sequence of names, got {value!r}")
    names = tuple(value)
    if not all(isinstance(v, str) for v in names):
        raise TypeError(f"{name} must be a sequence of names, got {value!r}")
    object.__setattr__(owner, name, names)


def check_path(owner: object, name: str) -> None:
    """Field ``name`` of ``owner`` must be ``None`` or a path (``str`` or ``os.PathLike``).

    Raises
    ------
    TypeError
        Anything else.
    """
    value = getattr(owner, name)
    if value is not None and not isinstance(value, str | os.PathLike):
        raise TypeError(f"{name} must be a path, got {type(value).__name__}")
