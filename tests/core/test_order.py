"""``--order auto`` on synthetic errors with a known highest harmonic: it picks that harmonic,
no more and no fewer, at realistic noise, and says why."""

from __future__ import annotations

import numpy as np
import pytest

from ilctool.core.order import choose_order
from ilctool.errors import FitError

#: Amplitudes (m) of harmonics 1.. of each output: highest harmonic 3, 5 and 1.
AMPLITUDES = [
    [0.05, 0.02, 0.008],
    [0.03, 0.015, 0.01, 0.008, 0.006],
    [0.02],
]


def synthetic(seed: int, laps: int = 4, per_lap: int = 300, noise: float = 0.005,
              lap_noise: float = 0.0005) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Repeated error (random phases) + white noise (5 mm) + non-repeating lap-to-lap
    variation of every harmonic up to 12 (0.5 mm per coefficient), as a real flight has."""
    rng = np.random.default_rng(seed)
    theta = np.concatenate([2 * np.pi * (np.arange(per_lap) + rng.uniform(0, 1)) / per_lap
                            for _ in range(laps)])
    groups = np.repeat(np.arange(laps), per_lap)
    y = np.zeros((theta.size, len(AMPLITUDES)))
    for j, amps in enumerate(AMPLITUDES):
        y[:, j] = 0.01 * (j - 1)
        for k, amp in enumerate(amps, start=1):
            y[:, j] += amp * np.cos(k * theta + rng.uniform(0, 2 * np.pi))
        for lap in range(laps):
            sel = groups == lap
            for k in range(1, 13):
                y[sel, j] += lap_noise * (rng.normal() * np.cos(k * theta[sel])
                                          + rng.normal() * np.sin(k * theta[sel]))
    y += rng.normal(0.0, noise, y.shape)
    return theta, y, groups


@pytest.mark.parametrize("seed", range(12))
def test_picks_the_highest_harmonic(seed: int) -> None:
    theta, y, groups = synthetic(seed)
    choice = choose_order(theta, y, groups, ("x", "y", "z"))
    assert choice.per_output == (3, 5, 1)
    assert choice.order == 5
    assert choice.cap == 10 and choice.laps == 4
    assert choice.reasons[0].startswith("x: N=3 (significant: 1,2,3;")
    assert "order 5" in choice.reason
    doc = choice.describe()
    assert doc["per_output"] == {"x": 3, "y": 5, "z": 1}
    assert len(doc["z2"]) == 10


def test_three_laps_never_pick_more() -> None:
    """With 3 laps (the paper's average) the standard errors rest on 4 degrees of freedom:
    the test is stricter, so a weak top harmonic may be missed, but none is invented."""
    hits = 0
    for seed in range(10):
        theta, y, groups = synthetic(100 + seed, laps=3)
        got = choose_order(theta, y, groups, ("x", "y", "z")).per_output
        assert all(g <= t for g, t in zip(got, (3, 5, 1), strict=True))
        assert got[0] == 3 and got[2] == 1
        hits += got == (3, 5, 1)
    assert hits >= 6


def test_noise_only_picks_nothing_and_the_false_alarm_rate_is_bounded() -> None:
    picked = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        theta = np.tile(2 * np.pi * np.arange(200) / 200, 4)
        groups = np.repeat(np.arange(4), 200)
        y = rng.normal(0, 0.005, (theta.size, 2))
        picked += choose_order(theta, y, groups, ("a", "b")).order > 0
    # alpha = 0.01 per fit: expect ~0.4 of 40; allow two.
    assert picked <= 2


def test_threshold_is_the_f_quantile() -> None:
    from scipy import stats

    theta, y, groups = synthetic(1)
    choice = choose_order(theta, y, groups, ("x", "y", "z"), alpha=0.05, cap=4)
    assert choice.threshold == pytest.approx(2 * stats.f.ppf(1 - 0.05 / 12, 2, 6))
    # capped at 4: output y's 5th harmonic cannot be seen
    assert choice.per_output == (3, 4, 1)


def test_cap_follows_the_samples_per_lap_and_one_lap() -> None:
    theta, y, groups = synthetic(2, per_lap=40)
    assert choose_order(theta, y, groups, ("x", "y", "z")).cap == 5
    # One lap: classical standard errors, chi-square threshold.
    theta, y, groups = synthetic(3, laps=1, noise=0.002, lap_noise=0.0)
    choice = choose_order(theta, y, groups, ("x", "y", "z"))
    assert choice.laps == 1 and choice.per_output == (3, 5, 1)


def test_bad_input() -> None:
    theta, y, groups = synthetic(0)
    with pytest.raises(FitError, match="cap"):
        choose_order(theta, y, groups, ("x", "y", "z"), cap=0)
    with pytest.raises(FitError, match="alpha"):
        choose_order(theta, y, groups, ("x", "y", "z"), alpha=1.5)
    with pytest.raises(FitError, match="output names"):
        choose_order(theta, y, groups, ("x", "y"))
    with pytest.raises(FitError, match="too few"):
        choose_order(theta[:7], y[:7], groups[:7], ("x", "y", "z"))
