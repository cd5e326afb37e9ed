r"""Design of the identification experiments: the perturbation set of :math:`J_0 .. J_N`.

Pure numpy, no I/O. :func:`excitation_design` returns the corrections to fly (each input
channel, cosine and sine, k = 0..N, with a chosen amplitude, or all harmonics at once) so that
:func:`ilctool.core.identification.estimation.estimate_jacobians` can solve for every :math:`J_k`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ilctool.core.types import Corrections
from ilctool.errors import IdentificationError

__all__ = ["DESIGNS", "excitation_design"]

#: Experiment designs of :func:`excitation_design`.
DESIGNS = ("separate", "combined")


def _amplitudes(amplitudes: Mapping[str, float] | Sequence[float] | float,
                inputs: Sequence[str]) -> np.ndarray:
    if isinstance(amplitudes, Mapping):
        unknown = [k for k in amplitudes if k not in inputs]
        if unknown:
            raise IdentificationError(f"amplitude for unknown input(s) {unknown}; inputs are "
                                      f"{list(inputs)}")
        missing = [n for n in inputs if n not in amplitudes]
        if missing:
            raise IdentificationError(f"no excitation amplitude for input(s) {missing}")
        amp = np.array([float(amplitudes[n]) for n in inputs])
    elif np.ndim(amplitudes) == 0:
        amp = np.full(len(inputs), float(amplitudes))  # type: ignore[arg-type]
    else:
        amp = np.array([float(a) for a in amplitudes])  # type: ignore[union-attr]
        if amp.shape != (len(inputs),):
            raise IdentificationError(f"{amp.size} amplitudes for {len(inputs)} inputs")
    if not np.all(np.isfinite(amp)) or np.any(amp < 0) or not np.any(amp > 0):
        raise IdentificationError(
            f"excitation amplitudes must be >= 0 and not all zero, got {amp.tolist()}")
    return amp


def excitation_design(
    order: int,
    inputs: Sequence[str],
    amplitudes: Mapping[str, float] | Sequence[float] | float,
    omega: float,
    *,
    design: str = "separate",
    base: Corrections | None = None,
    include_baseline: bool = True,
) -> list[Corrections]:
    r"""The perturbation set that identifies ``J_0 .. J_N`` by :func:`estimate_jacobians`.

    Parameters
    ----------
    order : int
        N.
    inputs : sequence of str
        The m correction channels.
    amplitudes : mapping, sequence or float
        Perturbation amplitude per channel, in the channel's unit (rig: m/s^2, rad/s). Choose it
        large against the noise (the responses are about ``|J| * amplitude``) and small enough
        for the loop to stay linear. Zero: do not excite that channel (declare it ``no_effect``
        in :func:`estimate_jacobians`).
    omega : float
        rad/s, the circle rate.
    design : {"separate", "combined"}
        ``separate``: one coefficient per flight: ``r0[ch]`` for every channel, then
        ``r_k[ch]`` (cosine) and ``s_k[ch]`` (sine) for k = 1..N: ``m (2N + 1)`` flights
        (``m`` counts the excited channels). ``combined``: ``2m`` flights, flight ``j``
        perturbing coefficient ``j`` of ``[s_k; r_k]`` for every k >= 1 at once and
        ``r0[j mod m]`` with sign ``+`` (j < m) or ``-`` (j >= m); fewer flights, a peak
        correction up to ``(N + 1)`` times the amplitude.
    base : Corrections, optional
        Operating point the perturbations are added to (e.g. the current learned correction);
        default zero.
    include_baseline : bool
        Put the unperturbed ``base`` first (recommended: it measures the offset directly).

    Returns
    -------
    list of Corrections
        ``iteration`` numbers the flights (baseline 0); ``provenance["excitation"]`` records
        the design, the index and the perturbed coefficients.
    """
    if design not in DESIGNS:
        raise IdentificationError(f"unknown excitation design {design!r}; choose one of "
                                  f"{', '.join(DESIGNS)}")
    if int(order) != order or order < 0:
        raise IdentificationError(f"order must be a non-negative integer, got {order}")
    inputs = tuple(inputs)
    m = len(inputs)
    amp = _amplitudes(amplitudes, inputs)
    if base is None:
        base = Corrections.zero(order, omega, inputs)
    if tuple(base.inputs) != inputs or base.order != order:
        raise IdentificationError(
            f"base corrections (inputs {list(base.inputs)}, order {base.order}) do not match "
            f"the excitation (inputs {list(inputs)}, order {order})")
    perturbations: list[tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]] = []

    def empty() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.zeros(m), np.zeros((order, m)), np.zeros((order, m))

    active = [ch for ch in range(m) if amp[ch] > 0]
    if design == "separate":
        for ch in active:
            r0, r, s = empty()
            r0[ch] = amp[ch]
            perturbations.append((r0, r, s, [f"r0[{inputs[ch]}]"]))
        for k in range(1, order + 1):
            for which in ("r", "s"):
                for ch in active:
                    r0, r, s = empty()
                    (r if which == "r" else s)[k - 1, ch] = amp[ch]
                    perturbations.append((r0, r, s, [f"{which}_{k}[{inputs[ch]}]"]))
    else:
        na = len(active)
        for j in range(2 * na):
            r0, r, s = empty()
            ch = active[j % na]
            first = j < na
            r0[ch] = amp[ch] if first else -amp[ch]
            names = [f"{'+' if first else '-'}r0[{inputs[ch]}]"]
            for k in range(1, order + 1):
                (s if first else r)[k - 1, ch] = amp[ch]
                names.append(f"{'s' if first else 'r'}_{k}[{inputs[ch]}]")
            perturbations.append((r0, r, s, names))
    out = []
    if include_baseline:
        out.append(_with(base, np.zeros(m), np.zeros((order, m)), np.zeros((order, m)), 0,
                         design, []))
    for r0, r, s, names in perturbations:
        out.append(_with(base, r0, r, s, len(out) if include_baseline else len(out) + 1,
                         design, names))
    return out


def _with(base: Corrections, r0: np.ndarray, r: np.ndarray, s: np.ndarray, index: int,
          design: str, names: list[str]) -> Corrections:
    return Corrections(
        iteration=index, order=base.order, omega=base.omega, inputs=base.inputs,
        r0=base.r0 + r0, r=base.r + r, s=base.s + s, gamma=0.0, method="excitation",
        provenance={"excitation": {"design": design, "index": index, "perturbed": names,
                                   "base_iteration": base.iteration}})
