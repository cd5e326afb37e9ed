"""Fly the simulated rig and write what it flew: the identification experiments.

:func:`fly_excitation` writes, for each perturbation ``i`` of
:func:`~ilctool.sim.excitation.excitation_set`, the corrections file ``excite_XX.json`` and the
log ``excite_XX.mcap`` flown with it (its ``ilctool.run`` metadata carries the sha256 of the
corrections file, so ``ilctool identify`` can tell which correction each log flew). The same
files are what a user plans and flies on a real rig.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from ilctool.core.types import Corrections
from ilctool.errors import OutputExistsError
from ilctool.model.rig import RigParameters
from ilctool.sim.excitation import excitation_set

__all__ = ["ExcitationFlight", "fly_excitation", "log_name"]


@dataclass(frozen=True)
class ExcitationFlight:
    """One flown perturbation: the corrections file and the log."""

    index: int
    corrections: Path
    log: Path
    perturbed: tuple[str, ...]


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
