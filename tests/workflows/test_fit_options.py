"""FitOptions: the one options object of fit_log and fit_arrays, keyword arguments checked
into it (a wrong name or type names it), the laps of a topic map's [defaults]."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ilctool
from ilctool.core.order import DEFAULT_CAP
from ilctool.io.topics import preset
from ilctool.workflows.fit_options import LAPS, FitOptions, LogFiles


def _circle(rounds: int = 8, omega: float = 2.0, radius: float = 0.3):
    t = np.arange(0.0, rounds * 2 * np.pi / omega, 0.005)
    theta = omega * t
    ref = np.column_stack([radius * np.cos(theta), radius * np.sin(theta), np.ones_like(t)])
    u = 0.01 + 0.02 * np.cos(theta)
    meas = ref + np.column_stack([u * np.cos(theta), u * np.sin(theta), 0.003 + 0 * t])
    return t, meas, ref


def test_an_options_object_and_keyword_arguments_give_the_same_fit() -> None:
    t, meas, ref = _circle()
    by_kwargs = ilctool.fit_arrays(t, meas, ref, order=2, circles=4, settle=1)
    options = FitOptions(order=2, circles=4, settle=1)
    by_object = ilctool.fit_arrays(t, meas, ref, options)
    assert np.array_equal(by_kwargs.vector(), by_object.vector())
    assert by_kwargs.circles == by_object.circles == (3, 4, 5, 6)
    # keyword arguments replace the object's fields
    one = ilctool.fit_arrays(t, meas, ref, options, order=1)
    assert one.order == 1 and one.circles == (3, 4, 5, 6)
    # the closed form: u = 0.01 + 0.02 cos(theta), w = 0.003
    assert np.allclose(one.a0, [0.01, 0.0, 0.003], atol=1e-9)
    assert np.allclose(one.a[0], [0.02, 0.0, 0.0], atol=1e-9)


def test_a_wrong_name_or_type_is_an_error_naming_it() -> None:
    t, meas, ref = _circle()
    with pytest.raises(TypeError, match=r"fit_arrays\(\) got an unexpected keyword argument "
                                        "'cirlces'"):
        ilctool.fit_arrays(t, meas, ref, cirlces=3)
    with pytest.raises(TypeError, match="'topic_map'"):  # a log's option, not the arrays'
        ilctool.fit_arrays(t, meas, ref, topic_map=preset("mavros"))
    with pytest.raises(TypeError, match=r"fit_log\(\) got an unexpected keyword argument "
                                        "'windows'"):
        ilctool.fit_log("never-read.mcap", windows=(0.0, 1.0))
    with pytest.raises(TypeError, match="pendulum_length_m must be a number"):
        ilctool.fit_arrays(t, meas, ref, pendulum_length_m="0.5")
    with pytest.raises(TypeError, match="iteration must be an integer"):
        FitOptions(iteration="2")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="topic_map must be a TopicMap"):
        FitOptions(topic_map="px4")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="nominal must be a NominalPath"):
        FitOptions(nominal="path.csv")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="stamp must be one of header, log"):
        FitOptions(stamp="arrival")
    with pytest.raises(ValueError, match="order_cap must be at least 1"):
        FitOptions(order_cap=0)
    with pytest.raises(TypeError, match="options must be FitOptions"):
        ilctool.fit_arrays(t, meas, ref, {"order": 2})  # type: ignore[arg-type]
    # options that read a log are refused on arrays, by name
    with pytest.raises(ValueError, match="options iteration say how to read a log"):
        ilctool.fit_arrays(t, meas, ref, FitOptions(iteration=1))
    # values are checked when the fit starts, in messages naming the data
    with pytest.raises(ilctool.SegmentationError, match="^arrays: circles must be"):
        ilctool.fit_arrays(t, meas, ref, circles=0)


def test_options_are_frozen_and_numpy_numbers_are_accepted() -> None:
    options = FitOptions(iteration=np.int64(2), pendulum_length_m=np.float64(0.5),
                         outputs=["u", "v"])
    assert options.outputs == ("u", "v")
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.order = 3  # type: ignore[misc]
    assert FitOptions().order_cap == DEFAULT_CAP


def test_laps_not_given_come_from_the_topic_maps_defaults() -> None:
    nanobench = preset("nanobench")
    defaults = nanobench.defaults
    resolved = FitOptions(settle=None, circles=None, settle_time=None,
                          topic_map=nanobench).with_laps()
    expected = [defaults.settle, defaults.circles, defaults.settle_time_s]
    builtin = [LAPS.settle, LAPS.circles, LAPS.settle_time_s]
    assert [resolved.settle, resolved.circles, resolved.settle_time] == [
        b if d is None else d for d, b in zip(expected, builtin, strict=True)]
    # given values win; no map: the built-in choice
    assert FitOptions(settle=5, circles=None, topic_map=nanobench).with_laps().settle == 5
    plain = FitOptions(settle=None, circles=None, settle_time=None).with_laps()
    assert (plain.settle, plain.circles, plain.settle_time) == (2, 3, 0.0)


def test_log_files_checks_the_timescale_and_reads_no_file_it_is_not_given(tmp_path) -> None:
    with pytest.raises(ValueError, match="timescale must be a positive number"):
        LogFiles(timescale=0.0)
    files = LogFiles()
    assert files.topic_map() is None and files.trajectory(shaped=True) is None
    assert files.periodic_nominal() is None
    # a corrections file of a periodic path is no trajectory; a missing file neither
    corr = tmp_path / "corr.json"
    corr.write_text('{"format": "ilctool.corrections/1"}')
    assert LogFiles(nominal_file=corr).trajectory_kind(shaped=True) is None
    assert LogFiles(nominal_file=tmp_path / "missing.csv").trajectory_kind() is None
