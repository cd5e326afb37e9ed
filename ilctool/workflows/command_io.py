"""What every command needs around its one workflow: the all-or-nothing output transaction,
the numeric-failure message of the error boundary, the names its options offer.

The command line (:mod:`ilctool.cli`) reaches files only through workflows; these are the
pieces that are no single workflow's (:func:`ilctool.cli.main.main` wraps every command in
:func:`transaction`; the shared options list the topic presets and the learning laws).
Importing this module is light (no numpy): ``ilctool --help`` imports it.
"""

from __future__ import annotations

from typing import Any

from ilctool.core.learning.kalman import DEFAULT_PROCESS_NOISE
from ilctool.core.learning.monitor import DEFAULT_ALPHA, ON_DIVERGENCE
from ilctool.core.learning.pinv import DEFAULT_GAMMA
from ilctool.core.learning.supervised import LAWS
from ilctool.core.paths.segmentation import OUTPUTS
from ilctool.io.numbers import numeric_failure as message
from ilctool.io.outputs import check_outputs, transaction
from ilctool.io.topics import PRESET_NAMES, TABLE_PRESETS, LapDefaults, TopicMap

__all__ = ["LapDefaults", "PRESET_NAMES", "TABLE_PRESETS", "TopicMap", "check_outputs",
           "law_defaults", "numeric_failure", "output_names", "transaction"]


def numeric_failure(exc: BaseException) -> str | None:
    """The one-line message of a numerical failure no layer translated (``None``: a bug,
    shown as a traceback); :func:`ilctool.io.numbers.numeric_failure`."""
    return message(exc)


def output_names() -> tuple[str, ...]:
    """The error signals a fit of laps offers (``--outputs``): u, v, w, p, q."""
    return tuple(OUTPUTS)


def law_defaults() -> dict[str, Any]:
    """The learning laws and the defaults of their options (``update``, ``learn``):
    ``laws``, ``gamma``, ``process_noise``, ``alpha``, ``on_divergence``."""
    return {"laws": LAWS, "gamma": DEFAULT_GAMMA, "process_noise": DEFAULT_PROCESS_NOISE,
            "alpha": DEFAULT_ALPHA, "on_divergence": ON_DIVERGENCE}
