"""Old import paths and names, kept for one release with a ``DeprecationWarning``.

``import ilctool`` installs :class:`MovedModuleFinder`, so a notebook's
``from ilctool.core.circles import fit_circle`` still imports the module from its new home
(``ilctool.core.paths.circles``), the same module object, and warns once where it was imported.
A module whose names were renamed or moved gets its ``__getattr__`` from
:func:`deprecated_names`.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from collections.abc import Callable, Mapping, Sequence
from types import ModuleType

__all__ = ["MOVED", "MovedModuleFinder", "install", "deprecated_names"]

#: Old module path -> the module's home since ilctool 0.9; the old paths go in the next release.
MOVED: dict[str, str] = {
    "ilctool.core.circles": "ilctool.core.paths.circles",
    "ilctool.core.periodic": "ilctool.core.paths.periodic",
    "ilctool.core.period": "ilctool.core.paths.period",
    "ilctool.core.segmentation": "ilctool.core.paths.segmentation",
    "ilctool.core.frames": "ilctool.core.paths.frames",
    "ilctool.core.nominal": "ilctool.core.paths.nominal",
    "ilctool.core.trajectory": "ilctool.core.paths.trajectory",
    "ilctool.core.passes": "ilctool.core.paths.passes",
    "ilctool.core.shaped_trajectory": "ilctool.core.paths.shaped_trajectory",
    "ilctool.core.regularized": "ilctool.core.learning.regularized",
    "ilctool.core.kalman": "ilctool.core.learning.kalman",
    "ilctool.core.monitor": "ilctool.core.learning.monitor",
    "ilctool.core.supervised": "ilctool.core.learning.supervised",
    "ilctool.core.convergence": "ilctool.core.learning.convergence",
    "ilctool.core.transfer": "ilctool.core.learning.transfer",
    "ilctool.core.estimation": "ilctool.core.identification.estimation",
    "ilctool.core.excitation": "ilctool.core.identification.excitation",
    "ilctool.core.refinement": "ilctool.core.identification.refinement",
    "ilctool.core.reference_id": "ilctool.core.identification.reference_id",
    "ilctool.model.rig": "ilctool.rig.parameters",
    "ilctool.model.physics": "ilctool.rig.physics",
    "ilctool.model.linearize": "ilctool.rig.linearize",
    "ilctool.model.lqr": "ilctool.rig.lqr",
    "ilctool.model.identify": "ilctool.rig.identify",
    "ilctool.sim.plant": "ilctool.sim.rig.plant",
    "ilctool.sim.controller": "ilctool.sim.rig.controller",
    "ilctool.sim.estimator": "ilctool.sim.rig.estimator",
    "ilctool.sim.run": "ilctool.sim.rig.run",
    "ilctool.sim.excitation": "ilctool.sim.rig.excitation",
    "ilctool.sim.recording": "ilctool.sim.rig.recording",
    "ilctool.workflows.stack": "ilctool.workflows.setpoint_learning",
    "ilctool.workflows.stack_model": "ilctool.workflows.setpoint_model",
    "ilctool.workflows.stack_learn": "ilctool.workflows.learn_quad",
    "ilctool.model": "ilctool.rig",
}


class _AliasLoader(importlib.abc.Loader):
    def __init__(self, old: str, new: str) -> None:
        self.old, self.new = old, new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(f"{self.old} moved to {self.new}; the old import path goes in the next "
                      f"release", DeprecationWarning, stacklevel=2)
        return importlib.import_module(self.new)

    def exec_module(self, module: ModuleType) -> None:
        # the module is the new one, already executed; only the old name must point at it
        sys.modules[self.old] = module


class MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Finds an old module path in :data:`MOVED` and hands out the module from its new home."""

    def find_spec(self, fullname: str, path: Sequence[str] | None,
                  target: ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        new = MOVED.get(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(fullname, new))


def install() -> None:
    """Put the finder first on ``sys.meta_path``, once.

    First, because an old package path (``ilctool.model``) is the new package, and the path
    finder would otherwise load its old submodule paths a second time as new module objects.
    """
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedModuleFinder())


def deprecated_names(module: str, namespace: Mapping[str, object],
                     names: Mapping[str, str | tuple[str, str]]) -> Callable[[str], object]:
    """A module ``__getattr__`` handing out old names, each with a ``DeprecationWarning``.

    Parameters
    ----------
    module : str
        The module's ``__name__``.
    namespace : mapping
        The module's ``globals()`` (where a renamed name is found).
    names : mapping
        Old name -> its new home: a name of the same module (``"PeriodicFlight"``: "is
        renamed"), ``"package.module:name"`` (another module: "moved to"), or a pair of one of
        these and what to say instead (a changed signature: how to call the new one).

    Examples
    --------
    >>> __getattr__ = deprecated_names(__name__, globals(), {"Flight": "PeriodicFlight"})
    """

    def __getattr__(name: str) -> object:
        entry = names.get(name)
        if entry is None:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        new, what = entry if isinstance(entry, tuple) else (entry, "")
        if ":" in new:
            home, _, attr = new.partition(":")
            value = getattr(importlib.import_module(home), attr)
            what = what or f"moved to {home}.{attr}"
        else:
            value = namespace[new]
            what = what or f"is renamed {new}"
        warnings.warn(f"{module}.{name} {what}; the old name goes in the next release",
                      DeprecationWarning, stacklevel=2)
        return value

    return __getattr__
