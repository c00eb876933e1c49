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

A corpus is a folder with one subfolder of trials per task, or one corpus
store (:mod:`motionpatterns.io.store`, written by :func:`pack_corpus`): a
NetCDF file of many trials that each worker opens once and reads a trial at a
time from, so neither the client nor a worker holds the corpus in memory.
Learning from a corpus reads and frames every trial as a task of its own
(:func:`motionpatterns.pipeline.prepare_trial`), then fits each task from its
framed trials.

A trial or task that fails is reported by name with its error, and the others
go on (:class:`Outcome`). Results are those of one process: the same seed gives
the same beliefs and the same model files.
"""

from __future__ import annotations

import contextlib
import copy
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


def _waited(futures: Sequence[Any], desc: str, unit: str) -> None:
    """Wait for the futures, a progress bar counting them as they end (results stay there)."""
    from distributed import as_completed

    from motionpatterns._progress import progress

    for _ in progress(as_completed(futures), desc=desc, unit=unit, total=len(futures)):
        pass


# -- trials: files, or trials of a corpus store ----------------------------------------------

#: a trial: its file, or (store file, trial id)
TrialRef = str | tuple[str, str]

#: per worker process: the stores open, by file, with the file's size and change time
_STORES: dict[str, tuple[tuple[int, int], Any]] = {}


def _worker_store(path: str):
    """The store at ``path``, opened once per worker process (again when it changes)."""
    from motionpatterns.io.store import TrialStore

    st = os.stat(path)
    identity = (st.st_size, st.st_mtime_ns)
    hit = _STORES.get(path)
    if hit is None or hit[0] != identity:
        if hit is not None:
            hit[1].close()
        hit = (identity, TrialStore(path))
        _STORES[path] = hit
    return hit[1]


def read_ref(ref: TrialRef):
    """The one trial ``ref`` names (on a worker): a trial file, or a trial of a store."""
    from motionpatterns.io.load import load_one

    if isinstance(ref, str):
        return load_one(ref)
    store, trial_id = ref
    return _worker_store(store).read(trial_id)


def ref_name(ref: TrialRef) -> str:
    """How a trial is named in results and errors: its file, or ``STORE/TRIAL_ID``."""
    return ref if isinstance(ref, str) else f"{ref[0]}/{ref[1]}"


def trial_refs(paths: Sequence[str | Path]) -> list[tuple[TrialRef, str]]:
    """Each path as a trial, a corpus store as each of its trials (its index only is read).

    Returns (the reference a worker reads, with absolute paths; the trial's name
    in results, as given: ``FILE`` or ``STORE/TRIAL_ID``) per trial.
    """
    from motionpatterns.io.store import TrialStore, is_store

    refs: list[tuple[TrialRef, str]] = []
    for p in paths:
        name = str(Path(p).absolute())
        if Path(name).suffix.lower() == ".nc" and Path(name).is_file() and is_store(name):
            with TrialStore(name) as store:
                refs.extend(((name, tid), f"{p}/{tid}") for tid in store.trial_ids)
        else:
            refs.append((name, str(p)))
    return refs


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


def classify_file(
    trial: TrialRef, models: str, options: Mapping[str, Any]
) -> tuple[str, str | None]:
    """Classify the one trial ``trial`` names (on a worker): (JSON document, error).

    ``trial`` is a trial file or a (store, trial id) pair (:func:`read_ref`).
    ``options`` are :func:`motionpatterns.recognize.classify` keywords (and
    ``random_seed``); the document is :meth:`Classification.to_dict` with the
    trial's id and the library's fit method.
    """
    from motionpatterns.jsontypes import json_default
    from motionpatterns.recognize import classify

    try:
        opts = dict(options)
        lib = _worker_library(models, int(opts.get("random_seed", 0)))
        ds = read_ref(trial)
        result = classify(lib, ds, **opts)
        doc = {
            **result.to_dict(),
            "trial_id": str(ds.attrs.get("trial_id", "") or ref_name(trial)),
            "method": lib.method,
        }
        return json.dumps(doc, default=json_default), None
    except Exception as exc:  # one bad trial is reported, the others go on
        return "", _problem(exc, ref_name(trial))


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
        Trial files (NetCDF, session folders, CSVs), one trial each, or corpus
        stores, each standing for all of its trials (:func:`trial_refs`).
    client, scheduler, n_workers
        The cluster: a client, a scheduler's address, or a new local cluster of
        ``n_workers`` processes (:func:`open_client`).
    likelihood, partial, credible_mass, random_seed
        As :func:`motionpatterns.recognize.classify`.

    Returns
    -------
    list of Outcome
        One per trial, in order, named by its file or as ``STORE/TRIAL_ID``: its
        JSON document (``result``) or its ``error``.
    """
    from motionpatterns.recognize.library import load_libraries

    models = str(Path(models).absolute())
    load_libraries(models, random_seed=random_seed)  # refused here, and a folder merged once
    refs = trial_refs(trials)
    options = {
        "likelihood": likelihood,
        "partial": partial,
        "credible_mass": credible_mass,
        "random_seed": random_seed,
    }
    with contextlib.ExitStack() as stack:
        if client is None:
            client = stack.enter_context(open_client(scheduler, n_workers))
        futures = client.map(
            classify_file, [r for r, _ in refs], models=models, options=options, pure=False
        )
        done = _gathered(futures, "classify", "trial")
    return [
        Outcome(name, json.loads(doc) if err is None else None, err)
        for (_, name), (doc, err) in zip(refs, done, strict=True)
    ]


# -- learning ---------------------------------------------------------------------------


def describe_ref(
    ref: TrialRef, task: str, config: Mapping[str, Any] | None, load: Mapping[str, Any]
) -> tuple[list[Any], str | None]:
    """Read the trials ``ref`` names and frame them for ``task`` (on a worker).

    Returns (the framed trials, :func:`motionpatterns.pipeline.prepare_trial`,
    error). A file may hold several trials; a trial of a store is one.
    """
    from motionpatterns.io.load import load_any
    from motionpatterns.pipeline import prepare_trial

    try:
        trials = [read_ref(ref)] if isinstance(ref, tuple) else load_any(ref, **load)
        return [prepare_trial(ds, config, task=task) for ds in trials], None
    except Exception as exc:  # one bad trial is reported, the others go on
        return [], _problem(exc, ref_name(ref))


def learn_described(
    task: str,
    described: Sequence[tuple[list[Any], str | None]],
    out: str,
    options: Mapping[str, Any],
) -> tuple[str, str | None]:
    """Fit ``task`` from its framed trials into ``out/TASK.nc`` (on a worker).

    Trials that could not be read are left out; their errors come back in the
    document's ``unread`` (the sources' errors in order, None for those read), so
    that the framed trials never travel to the client.
    Returns (the JSON document ``{"task", "file", "trials", "unread"}``, error).
    """
    from motionpatterns.errors import InputError
    from motionpatterns.recognize import MotionLibrary

    unread = [err for _, err in described]
    try:
        opts = dict(options)
        trials = [t for framed, _ in described for t in framed]
        if not trials:
            raise InputError(f"no trial of task {task!r} could be read")
        seed = opts.pop("random_seed", 0)
        lib = MotionLibrary(**opts).fit({task: trials}, random_seed=seed)
        path = lib.save(Path(out) / f"{task}.nc")
        doc = {"task": task, "file": str(path), "trials": len(trials)}
        return json.dumps({**doc, "unread": unread}), None
    except Exception as exc:  # one bad task is reported, the others go on
        return json.dumps({"unread": unread}), _problem(exc, task)


def choose_described(
    tasks: Sequence[str],
    described: Mapping[str, Sequence[tuple[list[Any], str | None]]],
    out: str,
    random_seed: int,
) -> tuple[str, str | None]:
    """Choose the weights of the evidence of tasks learned apart into ``out/TASK.nc`` (on a
    worker), and write them into each task's file.

    The tasks' files are joined (:func:`~motionpatterns.recognize.library.merge_libraries`)
    and the weights chosen on their framed trials as one library learned from all of
    them chooses them (:meth:`~motionpatterns.recognize.MotionLibrary.choose_weights`);
    each file keeps its own posterior and calibration. Returns (the JSON document of
    the weights, :func:`~motionpatterns.recognize.store.weights_summary`, error).
    """
    from motionpatterns.recognize import MotionLibrary
    from motionpatterns.recognize.library import EVIDENCE_WEIGHTS, merge_libraries
    from motionpatterns.recognize.store import weights_summary

    try:
        paths = [Path(out) / f"{t}.nc" for t in tasks]
        libs = [MotionLibrary.load(p) for p in paths]
        merged = merge_libraries(libs, names=[str(p) for p in paths], random_seed=random_seed)
        trials = {t: [x for framed, _ in described[t] for x in framed] for t in tasks}
        merged.choose_weights(trials, random_seed=random_seed)
        for lib, path in zip(libs, paths, strict=True):
            for name in EVIDENCE_WEIGHTS:  # written into each task's file
                setattr(lib, f"{name}_", copy.deepcopy(getattr(merged, f"{name}_")))
            lib.save(path)
        return json.dumps(weights_summary(merged)), None
    except Exception as exc:  # the tasks stay learned, at weights not chosen
        return json.dumps({}), _problem(exc, "choosing the weights of the evidence")


def corpus_tasks(corpus: str | Path) -> dict[str, list[TrialRef]]:
    """The tasks of a corpus, and their trials.

    A corpus is a folder with one subfolder per task, named as the task, holding
    that task's trials in any form :func:`motionpatterns.io.load.load_any` reads
    (NetCDF files, session folders, position CSVs; hidden entries are skipped);
    or a corpus store (:func:`pack_corpus`), whose trials' ``task`` names their
    task. Only the store's index is read.
    """
    from motionpatterns.errors import InputError
    from motionpatterns.io.load import trial_sources
    from motionpatterns.io.store import TrialStore, is_store

    root = Path(corpus).absolute()
    if root.is_file() and is_store(root):
        tasks: dict[str, list[TrialRef]] = {}
        with TrialStore(root) as store:
            for tid, task in zip(store.trial_ids, store.index["task"].values, strict=True):
                if not str(task):
                    raise InputError(f"trial {tid} has no task", path=root, field="task")
                tasks.setdefault(str(task), []).append((str(root), tid))
        return tasks
    if not root.is_dir():
        raise InputError("not a folder of task folders, nor a corpus store", path=root)
    tasks = {
        d.name: [str(s) for s in trial_sources(d)]
        for d in sorted(root.iterdir())
        if d.is_dir() and not d.name.startswith(".")
    }
    if not tasks:
        raise InputError("no task folders (one subfolder per task) in this corpus", path=root)
    return tasks


def pack_corpus(corpus: str | Path, out: str | Path) -> list[str]:
    """Pack a corpus folder (one subfolder of trials per task) into one corpus store.

    Trials are read one source at a time and streamed into ``out``
    (:func:`motionpatterns.io.store.write_store`), each trial's ``task`` set to
    its folder's name. Returns the trial ids in the store.
    """
    from motionpatterns.io.load import load_any
    from motionpatterns.io.store import write_store

    tasks = corpus_tasks(corpus)

    def trials() -> Iterator[Any]:
        for task, sources in tasks.items():
            for source in sources:
                read = [read_ref(source)] if isinstance(source, tuple) else load_any(source)
                for ds in read:
                    yield ds.assign_attrs(task=task)

    return write_store(trials(), out, total=None)


def learn_many(
    tasks: Mapping[str, Sequence[TrialRef | Path]],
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

    Every trial source (a file, a session folder, a trial of a store) is read
    and framed as a task of its own, then each task is fitted on a worker from
    its framed trials, as ``MotionLibrary(...).fit({task: trials}, random_seed)``
    in one process would. Then the weights of the evidence of the tasks learned
    are chosen together on a worker (:func:`choose_described`), as one library
    learned from all of them chooses them, and written into every task's file
    (each result's ``weights``). Tasks already in ``out`` are refused before
    anything is fitted.

    Parameters
    ----------
    tasks : mapping of str to sequence of trial references
        Per task, the files, folders or (store, trial id) pairs of its trials
        (:func:`corpus_tasks`).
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
        One per task, in order, then one per trial source that could not be read
        (named by its file or as ``STORE/TRIAL_ID``; its task is learned from
        the others).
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
    load = options.pop("load")
    names = list(tasks)
    refs = {
        t: [r if isinstance(r, tuple) else str(Path(r).absolute()) for r in tasks[t]] for t in names
    }
    with contextlib.ExitStack() as stack:
        if client is None:
            client = stack.enter_context(open_client(scheduler, n_workers))
        described = {
            t: client.map(
                describe_ref, refs[t], task=t, config=options["config"], load=load, pure=False
            )
            for t in names
        }
        fits = [
            client.submit(learn_described, t, described[t], str(folder), options, pure=False)
            for t in names
        ]
        every = [f for t in names for f in described[t]]
        _waited([*every, *fits], "learn", "step")
        done = [(json.loads(doc), err) for doc, err in client.gather(fits)]
        # the tasks learned apart are weighed as one library learned from them all weighs them
        learned = [t for t, (_, err) in zip(names, done, strict=True) if err is None]
        weights: dict[str, Any] = {"chosen": False}
        if len(learned) >= 2:
            chosen = client.submit(
                choose_described,
                learned,
                {t: described[t] for t in learned},
                str(folder),
                random_seed,
                pure=False,
            )
            _waited([chosen], "weights", "step")
            text, problem = chosen.result()
            weights = json.loads(text) if problem is None else {"chosen": False, "error": problem}
        for doc, err in done:
            if err is None:
                doc["weights"] = weights
    problems = [
        Outcome(ref_name(r), None, unread)
        for t, (doc, _) in zip(names, done, strict=True)
        for r, unread in zip(refs[t], doc.pop("unread"), strict=True)
        if unread is not None
    ]
    return [
        *(
            Outcome(t, doc if err is None else None, err)
            for t, (doc, err) in zip(names, done, strict=True)
        ),
        *problems,
    ]
