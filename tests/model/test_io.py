"""Model files: round trip, and refusal of truncated, edited or foreign files."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from motionpatterns.errors import ModelFileError
from motionpatterns.model import load, save

pytestmark = pytest.mark.slow


@pytest.fixture()
def saved(recovery_fits, tmp_path: Path) -> tuple[object, Path]:
    lib, _ = recovery_fits[0]
    path = save(lib, tmp_path / "models")
    return lib, path


def test_round_trip(saved) -> None:
    lib, path = saved
    assert path.name == f"{lib.name}.nc"
    back = load(path)
    assert type(back) is type(lib)
    assert back.model_config == lib.model_config
    assert back.sampler_config == lib.sampler_config
    assert back.tasks == lib.tasks
    assert back.model_id == lib.model_id
    np.testing.assert_array_equal(
        back.posterior["theta_dir"].values, lib.posterior["theta_dir"].values
    )
    np.testing.assert_array_equal(back.packed.y, lib.packed.y)
    assert back.packed.counts["dir"].dtype == np.int64
    assert not list(path.parent.glob("*.tmp"))


def test_truncated_file(saved) -> None:
    _, path = saved
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match=path.name):
        load(path)


def test_edited_array(saved) -> None:
    _, path = saved
    with h5py.File(path, "r+") as f:
        ds = f["posterior/theta_dir"]
        values = ds[...]
        values.flat[0] += 0.01
        ds[...] = values
    with pytest.raises(ModelFileError, match="checksum"):
        load(path)


def _set_attr(path: Path, key: str, value: str) -> None:
    with h5py.File(path, "r+") as f:
        f["posterior"].attrs[key] = value


def test_wrong_version(saved) -> None:
    _, path = saved
    _set_attr(path, "mp_version", "0.0.0-other")
    with pytest.raises(ModelFileError, match=r"version|written by"):
        load(path)


def test_edited_config(saved) -> None:
    _, path = saved
    with h5py.File(path, "r") as f:
        config = json.loads(f["posterior"].attrs["mp_config"])
    config["model_config"]["conc_log_sd"] = 9.0
    _set_attr(path, "mp_config", json.dumps(config))
    with pytest.raises(ModelFileError, match="model id"):
        load(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="no such"):
        load(tmp_path / "absent.nc")
