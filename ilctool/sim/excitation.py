"""Fly the identification experiments on the simulated rig: one log per perturbation.

:func:`excitation_set` is the perturbation set of
:func:`~ilctool.core.identification.excitation_design` for the rig's inputs, with default
amplitudes sized for it (responses of 2-6 cm at the default circle, far above the noise of the
``paper`` scenario's fits and small enough for the loop to stay linear). :func:`fly_excitation`
writes, for each perturbation ``i``, the corrections file ``excite_XX.json`` and the log
``excite_XX.mcap`` flown with it (its ``ilctool.run`` metadata carries the sha256 of the
corrections file, so ``ilctool identify`` can tell which correction each log flew). The same
files are what a user plans and flies on a real rig.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ilctool.core.identification import excitation_design
from ilctool.core.types import Corrections
from ilctool.errors import OutputExistsError
from ilctool.model.rig import INPUT_NAMES, RigParameters

__all__ = ["DEFAULT_AMPLITUDES", "ExcitationFlight", "excitation_set", "fly_excitation",
           "log_name"]

#: Perturbation amplitude per rig input: thrust m/s^2, rates rad/s.
DEFAULT_AMPLITUDES: Mapping[str, float] = {"a": 1.5, "mu_dot": 0.45, "nu_dot": 0.45,
                                           "alpha_dot": 0.45}


@dataclass(frozen=True)
class ExcitationFlight:
    """One flown perturbation: the corrections file and the log."""

    index: int
    corrections: Path
    log: Path
    perturbed: tuple[str, ...]


def excitation_set(order: int = 1, amplitudes: Mapping[str, float] | None = None, *,
                   params: RigParameters | None = None, design: str = "separate",
                   base: Corrections | None = None,
                   inputs: Sequence[str] = INPUT_NAMES) -> list[Corrections]:
    """The perturbation set for the rig (baseline first); see
    :func:`~ilctool.core.identification.excitation_design`."""
    amps = {k: v for k, v in DEFAULT_AMPLITUDES.items() if k in inputs}
    amps.update(dict(amplitudes or {}))   # an unknown name is refused by excitation_design
    omega = (params or RigParameters()).omega if base is None else base.omega
    return excitation_design(order, inputs, amps, omega, design=design, base=base)


def log_name(index: int, fmt: str) -> str:
    """File name of the log of perturbation ``index`` for a log format."""
    stem = f"excite_{index:02d}"
    return {"mcap": f"{stem}.mcap", "rosbag1": f"{stem}.bag"}.get(fmt, stem)


def fly_excitation(
    out_dir: str | os.PathLike[str],
    *,
    order: int = 1,
    amplitudes: Mapping[str, float] | None = None,
    design: str = "separate",
    scenario: str = "paper",
    params: RigParameters | None = None,
    circles: float = 5.0,
    seed: int = 0,
    fmt: str = "mcap",
    base: Corrections | None = None,
    force: bool = False,
    progress: Callable[[ExcitationFlight], None] | None = None,
) -> list[ExcitationFlight]:
    """Fly every perturbation of :func:`excitation_set` and write its corrections and log.

    Parameters
    ----------
    out_dir : path
        Directory for ``excite_XX.json`` and the logs (created; must not hold them already
        unless ``force``).
    order, amplitudes, design, base
        The perturbation set.
    scenario, params, circles, seed
        What to fly: flight ``i`` uses seed ``seed + i`` (independent noise).
    fmt : str
        Log format (``mcap``, ``rosbag2``, ``rosbag2-mcap``, ``rosbag1``).
    progress : callable, optional
        Called with each :class:`ExcitationFlight` when written.

    Returns
    -------
    list of ExcitationFlight

    Raises
    ------
    IlcError
        A bad scenario, format or perturbation set (before anything is written), an existing
        output without ``force``, or a flight that crashed. The flights written before a crash
        stay (each a complete corrections file and log); the crashed flight's corrections file
        is removed.
    """
    from ilctool.errors import LogFormatError
    from ilctool.io.files import sha256_file, write_corrections
    from ilctool.io.writers import FORMATS, write_log
    from ilctool.sim.recording import to_recording
    from ilctool.sim.run import SimConfig, simulate
    from ilctool.sim.scenarios import load_scenario

    out = Path(out_dir)
    params = params or RigParameters()
    corrs = excitation_set(order, amplitudes, params=params, design=design, base=base)
    scen = load_scenario(scenario)
    if fmt not in FORMATS:
        raise LogFormatError(f"unknown log format {fmt!r}; choose one of: {', '.join(FORMATS)}")
    out.mkdir(parents=True, exist_ok=True)
    if not force:
        clash = [p for i in range(len(corrs))
                 for p in (out / f"excite_{i:02d}.json", out / log_name(i, fmt)) if p.exists()]
        if clash:
            raise OutputExistsError(f"{clash[0]}: already exists (use --force to overwrite)")
    flights = []
    for i, corr in enumerate(corrs):
        cpath = out / f"excite_{i:02d}.json"
        lpath = out / log_name(i, fmt)
        write_corrections(cpath, corr, force=force)
        try:
            result = simulate(SimConfig(scenario=scen, circles=circles, params=params,
                                        corrections=corr, seed=seed + i,
                                        corrections_sha256=sha256_file(cpath)))
            write_log(lpath, to_recording(result), fmt, force=force)
        except BaseException:
            cpath.unlink(missing_ok=True)   # no corrections file without its log
            raise
        flight = ExcitationFlight(index=i, corrections=cpath, log=lpath,
                                  perturbed=tuple(corr.provenance["excitation"]["perturbed"]))
        flights.append(flight)
        if progress is not None:
            progress(flight)
    return flights
