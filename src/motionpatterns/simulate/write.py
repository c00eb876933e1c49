"""Write simulated trials to disk, as the real recordings would arrive.

Each simulated session goes through the same path as a recording: per-sensor
streams on their own clocks, merged by :func:`motionpatterns.io.sync.sync_session`.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

from tqdm.auto import tqdm

from motionpatterns.errors import InputError
from motionpatterns.io.format import check_rate_hz
from motionpatterns.io.netcdf import save_trial
from motionpatterns.io.session_io import write_session
from motionpatterns.io.sync import sync_session

#: the most trials one call writes (tasks x subjects x trials)
MAX_TRIALS = 100_000


def write_simulated(
    out: str | Path,
    *,
    tasks: Sequence[str] | None = None,
    subjects: int = 3,
    trials: int = 7,
    seed: int = 0,
    fmt: str = "netcdf",
    rate_hz: float = 100.0,
    pack: bool = True,
    progress: bool = False,
) -> list[Path]:
    """Simulate trials and write them to ``out``.

    Parameters
    ----------
    out : str or Path
        Output folder (created).
    tasks : sequence of str, optional
        Tasks to simulate; all by default.
    subjects, trials : int
        Number of subjects, and trials per subject and task.
    seed : int
        Dataset seed; the same seed writes the same files.
    fmt : {"netcdf", "csv"}
        One synchronised NetCDF trial per file, or one session folder of raw
        per-sensor CSVs (each on its own clock) per trial.
    rate_hz : float
        Rate of the common timeline of the NetCDF trials, at most
        :data:`motionpatterns.io.format.MAX_RATE_HZ`.
    pack : bool
        Store NetCDF sensor variables as 16-bit integers at the resolution of
        :data:`motionpatterns.io.format.RESOLUTION` (see
        :func:`motionpatterns.io.netcdf.save_trial`).
    progress : bool
        Show a progress bar.

    Returns
    -------
    list of Path
        The files or folders written, in order.
    """
    from motionpatterns.simulate.core import iter_sessions
    from motionpatterns.simulate.tasks import TASKS

    if fmt not in ("netcdf", "csv"):
        raise InputError(f"unknown format {fmt!r}; use 'netcdf' or 'csv'", field="format")
    for t in tasks or ():
        if t not in TASKS:
            raise InputError(f"unknown task {t!r}; known: {', '.join(TASKS)}", field="tasks")
    if subjects < 1 or trials < 1:
        raise InputError("subjects and trials must be at least 1", field="subjects/trials")
    total = len(tasks or TASKS) * subjects * trials
    if total > MAX_TRIALS:
        raise InputError(
            f"{total} trials asked for; at most {MAX_TRIALS} are simulated in one run",
            field="subjects/trials",
        )
    check_rate_hz(rate_hz)
    out = Path(out)
    n = len(tasks or TASKS) * subjects * trials
    sessions = iter_sessions(tasks=tasks, subjects=subjects, trials=trials, seed=seed)
    # every trial is written into a hidden staging folder first and moved into ``out``
    # only when all are written: a full disk or Ctrl-C leaves ``out`` as it was
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".simulate.", suffix=".tmp", dir=out))
    try:
        staged: list[Path] = []
        for session in tqdm(sessions, total=n, desc="simulate", unit="trial", disable=not progress):
            name = str(session.meta["trial_id"])
            if fmt == "csv":
                staged.append(write_session(session, stage / name, overwrite=True))
            else:
                ds = sync_session(session, rate_hz=rate_hz)
                staged.append(save_trial(ds, stage / f"{name}.nc", pack=pack))
        return [_move_into(path, out / path.name) for path in staged]
    except OSError as exc:  # name the file in ``out``, not in the staging folder
        if created:
            shutil.rmtree(out, ignore_errors=True)
        inside = exc.filename is not None and Path(exc.filename).is_relative_to(stage)
        if not inside or exc.errno is None:
            raise
        rel = Path(exc.filename).relative_to(stage)
        raise OSError(exc.errno, exc.strerror, str(out / rel)) from exc
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _move_into(path: Path, target: Path) -> Path:
    """Rename a staged file or session folder onto ``target``, replacing an old one."""
    if target.is_dir():
        shutil.rmtree(target)
    os.replace(path, target)
    return target
