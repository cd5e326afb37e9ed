"""Old import paths of moved modules: the same module from its new home, with a warning."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from ilctool._moved import MOVED


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_path_is_the_new_module_and_warns(old):
    new = importlib.import_module(MOVED[old])
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"{old} moved to {MOVED[old]}"):
        module = importlib.import_module(old)
    assert module is new


def test_from_import_of_an_old_module_in_a_fresh_interpreter():
    code = ("import warnings; warnings.simplefilter('error', DeprecationWarning)\n"
            "try:\n"
            "    from ilctool.core.circles import fit_circle\n"
            "except DeprecationWarning as w:\n"
            "    print('warned:', w)\n"
            "warnings.simplefilter('ignore')\n"
            "from ilctool.core.circles import fit_circle\n"
            "from ilctool.core.paths.circles import fit_circle as new\n"
            "print(fit_circle is new)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.splitlines() == [
        "warned: ilctool.core.circles moved to ilctool.core.paths.circles; the old import path "
        "goes in the next release", "True"]


def test_names_of_the_old_learning_module_are_found_on_its_package():
    import ilctool.core.learning as package
    from ilctool.core.learning import pinv

    with pytest.warns(DeprecationWarning, match="moved to ilctool.core.learning.pinv"):
        assert package.law_update is pinv.law_update
    with pytest.warns(DeprecationWarning, match="pinv.update is renamed law_update"):
        assert package.update is pinv.law_update
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        package.nothing  # noqa: B018


def test_every_new_home_exists_and_no_old_module_is_left_behind():
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    for old, new in MOVED.items():
        importlib.import_module(new)
        stem = root.joinpath(*old.split("."))
        assert not stem.with_suffix(".py").exists() and not (stem / "__init__.py").exists(), old


def test_deprecated_names_renamed_moved_and_explained():
    from ilctool._moved import deprecated_names

    namespace = {"New": object()}
    getattr_ = deprecated_names("pkg.mod", namespace, {
        "Old": "New", "Far": "ilctool.core.types:FourierFit",
        "Said": ("New", "is deprecated: call New(x) instead")})
    with pytest.warns(DeprecationWarning, match=r"^pkg\.mod\.Old is renamed New; the old name "
                                                r"goes in the next release$"):
        assert getattr_("Old") is namespace["New"]
    from ilctool.core.types import FourierFit

    with pytest.warns(DeprecationWarning, match=r"pkg\.mod\.Far moved to "
                                                r"ilctool\.core\.types\.FourierFit;"):
        assert getattr_("Far") is FourierFit
    with pytest.warns(DeprecationWarning, match=r"Said is deprecated: call New\(x\) instead;"):
        assert getattr_("Said") is namespace["New"]
    with pytest.raises(AttributeError, match="module 'pkg.mod' has no attribute 'Nothing'"):
        getattr_("Nothing")
