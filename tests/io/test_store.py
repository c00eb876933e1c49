"""The corpus store: many trials in one file, each read on its own (motionpatterns.io.store)."""

from __future__ import annotations

import netCDF4
import numpy as np
import pytest
import xarray as xr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from io_synthetic import make_session

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.io import from_tslearn, load_any, load_trial, save_trial, sync_session
from motionpatterns.io.store import OBS_CHUNK, TrialStore, is_store, write_store


def _position_trial(n: int, seed: int, d: int = 2, trial_id: str | None = None) -> xr.Dataset:
    ds = from_tslearn(np.random.default_rng(seed).normal(size=(1, n, d)), rate_hz=50.0)[0]
    if trial_id is not None:
        ds.attrs["trial_id"] = trial_id
    return ds


@pytest.fixture(scope="module")
def mixed() -> list[xr.Dataset]:
    """Trials of three layouts interleaved: sessions, 2-D and 3-D positions; an id repeated."""
    a = sync_session(make_session(duration=1.0, seed=1))
    b = sync_session(make_session(duration=1.5, seed=2))
    b.attrs["trial_id"] = "t/002 b"
    return [
        b,
        _position_trial(17, 0, trial_id="p"),
        a,
        _position_trial(900, 1, d=3, trial_id="p"),
        _position_trial(3, 2),
    ]


def test_trials_come_back_as_written_and_in_order(tmp_path, mixed) -> None:
    path = tmp_path / "corpus.nc"
    ids = write_store(iter(mixed), path)
    assert ids[:4] == ["t/002 b", "p", "t001", "p_2"]
    assert len(set(ids)) == len(ids)
    assert is_store(path) and not is_store(tmp_path / "missing.nc")
    with TrialStore(path) as store:
        assert len(store) == len(mixed) and store.trial_ids == ids
        assert list(store.index["n_time"].values) == [d.sizes[dims.TIME] for d in mixed]
        assert list(store.index["task"].values) == [d.attrs["task"] for d in mixed]
        for k, (tid, ds) in enumerate(zip(ids, mixed, strict=True)):
            expected = ds.assign_attrs(trial_id=tid)
            xr.testing.assert_identical(store.read(k), expected)
            xr.testing.assert_identical(store.read(tid), expected)
        with netCDF4.Dataset(path) as nc:
            assert len(nc.groups) == 3  # one group per layout
    # every reader of a set of trials reads it
    assert [d.attrs["trial_id"] for d in load_any(path)] == ids
    with pytest.raises(InputError, match="load_trials"):
        load_trial(path)


@settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(lengths=st.lists(st.integers(1, 3 * OBS_CHUNK), min_size=1, max_size=6))
def test_trials_of_any_lengths_across_chunks(tmp_path_factory, lengths) -> None:
    trials = [_position_trial(n, k, trial_id=f"t{k}") for k, n in enumerate(lengths)]
    path = tmp_path_factory.mktemp("store") / "s.nc"
    write_store(trials, path)
    with TrialStore(path) as store:
        for k in reversed(range(len(trials))):  # any order of reads
            xr.testing.assert_identical(store.read(k), trials[k])


def test_bad_stores_and_trials_are_named(tmp_path, mixed) -> None:
    path = tmp_path / "s.nc"
    write_store(mixed[:2], path)
    with TrialStore(path) as store:
        with pytest.raises(InputError, match="no trial 'nope'"):
            store.read("nope")
        with pytest.raises(InputError, match="no trial number 7"):
            store.read(7)
    # a row size that does not add up to the samples stored
    with netCDF4.Dataset(path, "a") as nc:
        g = next(iter(nc.groups.values()))
        g["row_size"][0] = g["row_size"][0] + 1
    with pytest.raises(InputError, match="row_size"):
        TrialStore(path)
    # a truncated file, and a trial file that is not a store
    data = (tmp_path / "s.nc").read_bytes()
    (tmp_path / "cut.nc").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"cut\.nc"):
        TrialStore(tmp_path / "cut.nc")
    one = save_trial(mixed[1], tmp_path / "one.nc")
    with pytest.raises(InputError, match="not a trial store"):
        TrialStore(one)
    # a stored value out of range is refused when read, naming the trial
    good = tmp_path / "good.nc"
    write_store([mixed[1]], good)
    with netCDF4.Dataset(good, "a") as nc:
        next(iter(nc.groups.values()))["position"][0, 0] = np.inf
    with TrialStore(good) as store, pytest.raises(InputError, match=r"good\.nc/p.*position"):
        store.read(0)
    # nothing written when a trial cannot be stored
    target = tmp_path / "no.nc"
    bad = mixed[1].copy()
    del bad.attrs["task"]
    with pytest.raises(InputError, match="'task'"):
        write_store([mixed[1], bad], target)
    with pytest.raises(InputError, match="no trial to store"):
        write_store([], target)
    assert not [p for p in tmp_path.iterdir() if "no.nc" in p.name]
