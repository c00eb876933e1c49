"""Many trials and tasks at once, spread over the workers of a Dask cluster.

Describing and classifying a trial does not depend on any other trial, and a
task is fitted from its own trials only, so both spread over the processes of
a :mod:`dask.distributed` cluster: :func:`classify_many` sends every trial to a
worker, :func:`learn_many` every task. The same code runs on a
:class:`~distributed.LocalCluster` of this machine (the default: one
single-threaded worker process per core) and on an existing cluster, named by
its scheduler address (``scheduler=`` here, ``--scheduler`` on the command
line) or given as a ``client``.

What crosses to the workers are file names and settings, never models or
trials: each worker reads the trial files itself and the library once (the
library file is verified as every library file is; a folder is read as its
merged copy, :func:`motionpatterns.recognize.library.load_libraries`). So the
files must be where the workers can read them: on one machine always, on a
cluster a shared file system. What comes back is JSON text.

A trial or task that fails is reported by name with its error, and the others
go on (:class:`Outcome`). Results are those of one process: the same seed gives
the same beliefs and the same model files.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from distributed import Client


@dataclass(frozen=True)
class Outcome:
    """What one trial (or task) gave: its result, or the error that stopped it."""

    name: str  #: the trial's file (or the task)
    result: dict[str, Any] | None  #: the result's JSON document; None when it failed
    error: str | None = None  #: one line naming the file and the problem

    @property
    def ok(self) -> bool:
        return self.error is None


def _distributed() -> tuple[Any, Any]:
    """``distributed.Client`` and ``LocalCluster``, or an InputError saying how to install them."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        from motionpatterns.errors import InputError

        raise InputError(
            "batch work runs on Dask's distributed scheduler, which is not installed: "
            "pip install 'motionpatterns[cluster]'",
            field="batch",
        ) from exc
    return Client, LocalCluster


@contextlib.contextmanager
def open_client(scheduler: str | None = None, n_workers: int | None = None) -> Iterator[Client]:
    """A client of the cluster at ``scheduler``, or of a new local cluster.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``). Without one, a
        :class:`~distributed.LocalCluster` is started for the block and closed
        after it: ``n_workers`` processes of one thread each on loopback
        (default: one per core), no dashboard.
    n_workers : int, optional
        Workers of the local cluster (ignored with ``scheduler``).
    """
    Client, LocalCluster = _distributed()
    if scheduler is not None:
        with Client(scheduler) as client:
            yield client
        return
    n = n_workers if n_workers is not None else max(os.cpu_count() or 1, 1)
    with (
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def _gathered(futures: Sequence[Any], desc: str, unit: str) -> list[Any]:
    """The futures' results in their order, a progress bar counting them as they end."""
    from distributed import as_completed

    from motionpatterns._progress import progress

    index = {f.key: k for k, f in enumerate(futures)}
    out: list[Any] = [None] * len(futures)
    for future in progress(as_completed(futures), desc=desc, unit=unit, total=len(futures)):
        out[index[future.key]] = future.result()
    return out


# -- classification ----------------------------------------------------------------------

#: per worker process: the libraries read, by file, with what identifies their content
_LIBRARIES: dict[str, tuple[Any, Any]] = {}


def _worker_library(models: str, random_seed: int):
    """The library at ``models``, read once per worker process (again when it changes)."""
    from motionpatterns.recognize.library import library_sources, load_libraries

    path = Path(models)
    key = f"{models}\0{random_seed}"
    identity = library_sources(path, random_seed)
    hit = _LIBRARIES.get(key)
    if hit is None or hit[0] != identity:
        hit = (identity, load_libraries(path, random_seed=random_seed))
        _LIBRARIES[key] = hit
    return hit[1]


def _problem(exc: BaseException, name: str) -> str:
    """One line naming ``name`` and what went wrong."""
    from motionpatterns.errors import InputError

    if isinstance(exc, InputError):
        return exc.one_line()
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if name in text else f"{name}: {text}"


def classify_file(trial: str, models: str, options: Mapping[str, Any]) -> tuple[str, str | None]:
    """Classify the one trial in file ``trial`` (on a worker): (JSON document, error).

    ``options`` are :func:`motionpatterns.recognize.classify` keywords (and
    ``random_seed``); the document is :meth:`Classification.to_dict` with the
    trial's id and the library's fit method.
    """
    from motionpatterns.io.load import load_one
    from motionpatterns.jsontypes import json_default
    from motionpatterns.recognize import classify

    try:
        opts = dict(options)
        lib = _worker_library(models, int(opts.get("random_seed", 0)))
        ds = load_one(trial)
        result = classify(lib, ds, **opts)
        doc = {
            **result.to_dict(),
            "trial_id": str(ds.attrs.get("trial_id", "") or trial),
            "method": lib.method,
        }
        return json.dumps(doc, default=json_default), None
    except Exception as exc:  # one bad trial is reported, the others go on
        return "", _problem(exc, trial)


def classify_many(
    models: str | Path,
    trials: Sequence[str | Path],
    *,
    client: Client | None = None,
    scheduler: str | None = None,
    n_workers: int | None = None,
    likelihood: str | None = None,
    partial: bool = False,
    credible_mass: float = 0.94,
    random_seed: int = 0,
) -> list[Outcome]:
    """Classify many trial files against one library on a Dask cluster.

    Parameters
    ----------
    models : str or Path
        A library file or folder (:func:`~motionpatterns.recognize.library.load_libraries`);
        read here first, so that a bad library stops the batch before it starts.
    trials : sequence of str or Path
        Trial files (NetCDF, session folders, CSVs), one trial each.
    client, scheduler, n_workers
        The cluster: a client, a scheduler's address, or a new local cluster of
        ``n_workers`` processes (:func:`open_client`).
    likelihood, partial, credible_mass, random_seed
        As :func:`motionpatterns.recognize.classify`.

    Returns
    -------
    list of Outcome
        One per trial, in order: its JSON document (``result``) or its ``error``.
    """
    from motionpatterns.recognize.library import load_libraries

    models = str(Path(models).absolute())
    load_libraries(models, random_seed=random_seed)  # refused here, and a folder merged once
    names = [str(Path(t).absolute()) for t in trials]
    options = {
        "likelihood": likelihood,
        "partial": partial,
        "credible_mass": credible_mass,
        "random_seed": random_seed,
    }
    with contextlib.ExitStack() as stack:
        if client is None:
            client = stack.enter_context(open_client(scheduler, n_workers))
        futures = client.map(classify_file, names, models=models, options=options, pure=False)
        done = _gathered(futures, "classify", "trial")
    return [
        Outcome(str(t), json.loads(doc) if err is None else None, err)
        for t, (doc, err) in zip(trials, done, strict=True)
    ]


# -- learning ---------------------------------------------------------------------------


def learn_file(
    task: str, sources: Sequence[str], out: str, options: Mapping[str, Any]
) -> tuple[str, str | None]:
    """Learn ``task`` from the trials of ``sources`` into ``out/TASK.nc`` (on a worker).

    Returns (the JSON document ``{"task", "file", "trials"}``, error).
    """
    from motionpatterns.io.load import load_any
    from motionpatterns.recognize import MotionLibrary

    try:
        opts = dict(options)
        trials = [t for s in sources for t in load_any(s, **opts.pop("load", {}))]
        seed = opts.pop("random_seed", 0)
        lib = MotionLibrary(**opts).fit({task: trials}, random_seed=seed)
        path = lib.save(Path(out) / f"{task}.nc")
        return json.dumps({"task": task, "file": str(path), "trials": len(trials)}), None
    except Exception as exc:  # one bad task is reported, the others go on
        return "", _problem(exc, task)


def corpus_tasks(corpus: str | Path) -> dict[str, list[str]]:
    """The tasks of a corpus folder: one subfolder per task, named as the task.

    Each subfolder holds that task's trials in any form :func:`motionpatterns.io.load.load_any`
    reads (NetCDF files, session folders, position CSVs). Hidden entries are skipped.
    """
    from motionpatterns.errors import InputError

    root = Path(corpus)
    if not root.is_dir():
        raise InputError("not a folder of task folders", path=root)
    tasks = {
        d.name: [str(d.absolute())]
        for d in sorted(root.iterdir())
        if d.is_dir() and not d.name.startswith(".")
    }
    if not tasks:
        raise InputError("no task folders (one subfolder per task) in this corpus", path=root)
    return tasks


def learn_many(
    tasks: Mapping[str, Sequence[str | Path]],
    out: str | Path,
    *,
    client: Client | None = None,
    scheduler: str | None = None,
    n_workers: int | None = None,
    config: Mapping[str, Any] | None = None,
    model_config: Mapping[str, Any] | None = None,
    method: str | None = None,
    trajectory: bool = True,
    max_gap_s: float | None = None,
    random_seed: int = 0,
) -> list[Outcome]:
    """Learn every task into a library folder (``out/TASK.nc``) on a Dask cluster.

    Each task is fitted on a worker from its own trial files, as
    ``MotionLibrary(...).fit({task: trials}, random_seed)`` in one process
    would; the folder is then read as one library. Tasks already in ``out``
    are refused before anything is fitted.

    Parameters
    ----------
    tasks : mapping of str to sequence of paths
        Per task, the files or folders of its trials (:func:`corpus_tasks`).
    out : str or Path
        The library folder (created).
    client, scheduler, n_workers
        The cluster (:func:`open_client`).
    config, model_config, method, trajectory
        As :class:`motionpatterns.recognize.MotionLibrary`.
    max_gap_s : float, optional
        Longest run of missing samples filled when reading sensor recordings.
    random_seed : int
        Seed of every task's fit.

    Returns
    -------
    list of Outcome
        One per task, in order.
    """
    from motionpatterns.errors import InputError
    from motionpatterns.model.methods import DEFAULT_METHOD
    from motionpatterns.recognize.library import library_files
    from motionpatterns.recognize.store import check_task_name

    for task in tasks:
        check_task_name(task)
    folder = Path(out).absolute()
    if folder.exists() and not folder.is_dir():
        raise InputError("a library folder is needed here, not a file", path=folder)
    clash = sorted({f.stem for f in library_files(folder)} & set(tasks)) if folder.is_dir() else []
    if clash:
        raise InputError(f"tasks already in this library folder: {', '.join(clash)}", path=folder)
    folder.mkdir(parents=True, exist_ok=True)
    options: dict[str, Any] = {
        "config": None if config is None else dict(config),
        "model_config": None if model_config is None else dict(model_config),
        "method": DEFAULT_METHOD if method is None else method,
        "trajectory": trajectory,
        "random_seed": random_seed,
        "load": {} if max_gap_s is None else {"max_gap_s": max_gap_s},
    }
    names = list(tasks)
    sources = [[str(Path(s).absolute()) for s in tasks[t]] for t in names]
    with contextlib.ExitStack() as stack:
        if client is None:
            client = stack.enter_context(open_client(scheduler, n_workers))
        futures = client.map(
            learn_file, names, sources, out=str(folder), options=options, pure=False
        )
        done = _gathered(futures, "learn", "task")
    return [
        Outcome(t, json.loads(doc) if err is None else None, err)
        for t, (doc, err) in zip(names, done, strict=True)
    ]
