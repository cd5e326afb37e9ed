"""The exception hierarchy: one root, each class also the builtin it refines, all at the root."""

from __future__ import annotations

import builtins

import pytest

import ilctool
from ilctool import errors


@pytest.mark.parametrize("name", errors.__all__)
def test_every_error_derives_from_the_root_and_a_builtin(name):
    cls = getattr(errors, name)
    assert issubclass(cls, errors.IlcError)
    if cls is not errors.IlcError:
        builtin = [b for b in cls.__mro__ if getattr(builtins, b.__name__, None) is b
                   and b not in (Exception, BaseException, object)]
        assert builtin, f"{name} refines no builtin exception"
    assert getattr(ilctool, name) is cls and name in ilctool.__all__


def test_a_batch_worker_error_is_caught_as_a_runtime_error():
    from ilctool.workflows.batch_pool import WorkerDied, WorkerStartError

    for cls in (WorkerDied, WorkerStartError):
        with pytest.raises(RuntimeError):
            raise cls("the worker process died (signal 9)")
        assert issubclass(cls, ilctool.WorkerError)
