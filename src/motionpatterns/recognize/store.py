"""Library files and folders on disk: where a learned task goes, and adding it safely.

``learn`` writes a task into a library *file* (``lib.nc``: the file gains the
task, the others are not refitted) or a library *folder* (``lib/``: one file
per task, ``lib/TASK.nc``, classified together). Tasks learned together
(:func:`learn_tasks`, ``learn CORPUS/``) are fitted as one library, whose weights of
the evidence are chosen on their held-out trials
(:mod:`motionpatterns.recognize.weights`); a task added later joins at the weights
already there. A task name is a plain
identifier, so the file it names stays inside the folder. The whole
read-modify-write runs under the library's lock (:mod:`motionpatterns.io.lock`),
so concurrent runs adding tasks wait for each other and a task name that another
run has just learned is refused.
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import xarray as xr

from motionpatterns.errors import InputError
from motionpatterns.io.lock import library_lock
from motionpatterns.model.methods import DEFAULT_METHOD

#: the characters a task name may hold (it names the task's file in a library folder)
TASK_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")


def check_task_name(task: str) -> str:
    """``task`` if it is a plain identifier, else an :class:`InputError`.

    A task name starts with a letter or digit and holds only letters, digits and
    ``_ . + -``, without ``..``: no separator, no leading dot, not empty.
    """
    if not TASK_NAME.fullmatch(task) or ".." in task:
        raise InputError(
            "a task name starts with a letter or digit and holds only letters, digits and "
            "_ . + - (it names the task's file in a library folder)",
            field="task",
        )
    return task


def learn_target(out: str | Path, task: str) -> tuple[Path, Path | None]:
    """The library file a task is written to, and the library folder it joins (or None).

    Parameters
    ----------
    out : str or Path
        A ``.nc`` file, or a folder (existing, or named with a trailing ``/``).
    task : str
        The task name (:func:`check_task_name`).
    """
    check_task_name(task)
    text = str(out)
    p = Path(out)
    if p.is_dir() or text.endswith(("/", os.sep)):
        return p / f"{task}.nc", p
    if p.suffix != ".nc":
        raise InputError("a library file must end in .nc (a folder: end it with /)", path=p)
    return p, None


@contextlib.contextmanager
def _naming(path: Path) -> Iterator[None]:
    """Errors that name no file name ``path`` (the library a task is added to)."""
    try:
        yield
    except InputError as exc:
        if exc.path is not None:
            raise
        raise InputError(exc.problem, path=path, line=exc.line, field=exc.field) from exc


def learn_task(
    task: str,
    trials: Sequence[xr.Dataset],
    out: str | Path,
    *,
    config: Mapping[str, Any] | None = None,
    model_config: Mapping[str, Any] | None = None,
    method: str = DEFAULT_METHOD,
    trajectory: bool = True,
    random_seed: int | None = None,
    progress: bool = False,
    quiet: bool = False,
    config_path: str | Path | None = None,
) -> dict[str, Any]:
    """Learn ``task`` from ``trials`` into the library file or folder ``out``.

    Parameters
    ----------
    task : str
        The new task's name; refused when the target already holds it.
    trials : sequence of xarray.Dataset
        Its demonstrations.
    out : str or Path
        A library file (``.nc``; an existing one gains the task) or a folder
        (``out/TASK.nc``; it must join the folder's other files).
    config, model_config : mapping, optional
        Pipeline and model settings of a new library; for an existing library
        file the pipeline settings must equal its own.
    method, trajectory, random_seed, progress
        As :class:`~motionpatterns.recognize.MotionLibrary` and its ``fit``.
    quiet : bool
        Do not say on stderr that the run waits for another one's lock.
    config_path : str or Path, optional
        The settings file, named in errors about the settings.

    Returns
    -------
    dict
        ``task``, ``trials``, ``model`` (the file written), ``tasks`` (of that
        file), ``phases``, ``method``, ``diagnostics`` (NUTS: max r-hat, min ESS,
        divergences; None for the closed-form posterior), ``added`` (whether an
        existing file gained the task) and, for a folder, ``library_tasks``.
    """
    target, folder = learn_target(out, task)
    with library_lock(target, folder, quiet=quiet):
        return _learn_locked(
            task,
            trials,
            target,
            folder,
            config=config,
            model_config=model_config,
            method=method,
            trajectory=trajectory,
            random_seed=random_seed,
            progress=progress,
            config_path=config_path,
        )


def _learn_locked(
    task: str,
    trials: Sequence[xr.Dataset],
    target: Path,
    folder: Path | None,
    *,
    config: Mapping[str, Any] | None,
    model_config: Mapping[str, Any] | None,
    method: str,
    trajectory: bool,
    random_seed: int | None,
    progress: bool,
    config_path: str | Path | None,
) -> dict[str, Any]:
    from motionpatterns.pipeline import merge_config
    from motionpatterns.recognize.library import MotionLibrary, library_files

    # the libraries the new task joins: the target file, or every library of the folder
    files = library_files(folder) if folder else []
    if target.is_file() and target not in files:
        files.append(target)
    known = {f: MotionLibrary.load(f) for f in files}
    _refuse_known([task], known)
    added = target in known
    if added:
        lib = known.pop(target)
        if config is not None and merge_config(dict(config)) != merge_config(lib.config):
            raise InputError(
                "settings differ from those the library was learned with",
                path=config_path,
                field="config",
            )
        with _naming(target):
            lib.add_task(task, trials, random_seed=random_seed)
    else:
        lib = _new_library(config, model_config, method, trajectory, progress)
        lib.fit({task: trials}, random_seed=random_seed)
    summary = _joined_and_saved(lib, known, target, folder)
    return {
        "task": task,
        "trials": len(trials),
        **summary,
        "phases": lib.task_phases_[task],
        "added": added,
    }


def _refuse_known(tasks: Sequence[str], known: Mapping[Path, Any]) -> None:
    """An InputError naming the file when a library the new tasks join already holds one."""
    for f, other in known.items():
        for task in tasks:
            if task in other.tasks:
                raise InputError(f"task '{task}' is already in this library", path=f, field="task")


def _new_library(
    config: Mapping[str, Any] | None,
    model_config: Mapping[str, Any] | None,
    method: str,
    trajectory: bool,
    progress: bool,
) -> Any:
    from motionpatterns.recognize.library import MotionLibrary

    return MotionLibrary(
        config=None if config is None else dict(config),
        model_config=None if model_config is None else dict(model_config),
        sampler_config={"progressbar": progress},
        method=method,
        trajectory=trajectory,
    )


def _joined_and_saved(
    lib: Any, known: Mapping[Path, Any], target: Path, folder: Path | None
) -> dict[str, Any]:
    """Save ``lib`` at ``target`` once it can join the folder's other libraries ``known``;
    what every summary of ``learn`` says of it."""
    from motionpatterns.recognize.library import merge_libraries

    if known:  # a library folder is classified as one: refuse a file that cannot join it
        merge_libraries([*known.values(), lib], names=[*map(str, known), str(target)])
    target.parent.mkdir(parents=True, exist_ok=True)
    path = lib.save(target)
    summary: dict[str, Any] = {
        "model": str(path),
        "tasks": lib.tasks,
        "method": lib.method,
        "diagnostics": lib.sampler_diagnostics(),
    }
    if folder is not None:
        summary["library_tasks"] = [t for other in known.values() for t in other.tasks] + lib.tasks
    return summary


def learn_tasks(
    trials_by_task: Mapping[str, Sequence[xr.Dataset]],
    out: str | Path,
    *,
    name: str = "library",
    config: Mapping[str, Any] | None = None,
    model_config: Mapping[str, Any] | None = None,
    method: str = DEFAULT_METHOD,
    trajectory: bool = True,
    random_seed: int | None = None,
    progress: bool = False,
    quiet: bool = False,
) -> dict[str, Any]:
    """Learn several tasks together into a new library file.

    The tasks are fitted as one library (:meth:`MotionLibrary.fit`): their shared
    hyperparameters from all of them, and the weights of the evidence chosen on their
    held-out trials, where tasks learned one by one keep the weights of the first.

    Parameters
    ----------
    trials_by_task : mapping
        Task name -> its demonstrations (two tasks at least).
    out : str or Path
        A new library file (``.nc``; refused if it exists) or a library folder, which
        gains ``NAME.nc`` (its tasks must not be in the folder, and it must join the
        folder's other files).
    name : str
        The file's name in a folder.
    config, model_config, method, trajectory, random_seed, progress, quiet
        As :func:`learn_task`.

    Returns
    -------
    dict
        ``tasks``, ``trials`` (per task), ``model`` (the file written), ``method``,
        ``diagnostics``, ``weights`` (the feature weight and shape temper of complete
        trials, and the tables of trials in progress) and, for a folder,
        ``library_tasks``.
    """
    for task in trials_by_task:
        check_task_name(task)
    if len(trials_by_task) < 2:
        raise InputError(
            "learning tasks together needs two tasks or more (one: learn it with --task)",
            field="task",
        )
    target, folder = learn_target(out, name)  # a folder gains NAME.nc
    with library_lock(target, folder, quiet=quiet):
        return _learn_together(
            trials_by_task,
            target,
            folder,
            config=config,
            model_config=model_config,
            method=method,
            trajectory=trajectory,
            random_seed=random_seed,
            progress=progress,
        )


def _learn_together(
    trials_by_task: Mapping[str, Sequence[xr.Dataset]],
    target: Path,
    folder: Path | None,
    *,
    config: Mapping[str, Any] | None,
    model_config: Mapping[str, Any] | None,
    method: str,
    trajectory: bool,
    random_seed: int | None,
    progress: bool,
) -> dict[str, Any]:
    from motionpatterns.recognize.library import MotionLibrary, library_files

    if target.exists():
        raise InputError(
            "tasks learned together go into a new library file; this one exists", path=target
        )
    known = {f: MotionLibrary.load(f) for f in (library_files(folder) if folder else [])}
    _refuse_known(list(trials_by_task), known)
    lib = _new_library(config, model_config, method, trajectory, progress)
    lib.fit({str(t): list(v) for t, v in trials_by_task.items()}, random_seed=random_seed)
    return {
        **_joined_and_saved(lib, known, target, folder),
        "trials": {str(t): len(v) for t, v in trials_by_task.items()},
        "weights": weights_summary(lib),
        "alignment": lib.alignment_choice_,
    }


def weights_summary(lib: Any) -> dict[str, Any]:
    """The weights of a library's evidence, and whether they were chosen on held-out trials."""

    def table(value: Any) -> Any:
        if isinstance(value, Mapping):
            return {f"{float(f):g}": float(v) for f, v in value.items()}
        return None if value is None else float(value)

    choice = getattr(lib, "feature_weight_choice_", None) or {}
    return {
        "chosen": bool(choice.get("trials")),
        "feature_weight": float(lib.feature_weight_),
        "shape_temper": float(lib.shape_temper_),
        "partial_temper": table(lib.partial_temper_),
        "partial_feature_weight": table(lib.partial_feature_weight_),
    }
