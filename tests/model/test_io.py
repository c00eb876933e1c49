"""Model files: round trip, and refusal of truncated, edited or foreign files."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from motionpatterns.dims import SAMPLER_GROUP
from motionpatterns.errors import ModelFileError
from motionpatterns.model import load, save
from motionpatterns.model.data import FREE_QUANTITIES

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
    # the file holds the sampler's draws (float32); the posterior read back is derived
    # from them as at the fit, bit for bit
    with h5py.File(path, "r") as f:
        assert set(f["posterior"]) - {"chain", "draw"} == set(FREE_QUANTITIES)
        coordinates = list(lib.idata[SAMPLER_GROUP].data_vars)
        assert {f[SAMPLER_GROUP][v].dtype for v in coordinates} == {np.dtype("float32")}
    assert set(back.posterior.data_vars) == set(lib.posterior.data_vars)
    for var in lib.posterior.data_vars:
        np.testing.assert_array_equal(back.posterior[var].values, lib.posterior[var].values)
    for var in lib.idata[SAMPLER_GROUP].data_vars:
        np.testing.assert_array_equal(
            back.idata[SAMPLER_GROUP][var].values, lib.idata[SAMPLER_GROUP][var].values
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


def test_edited_array(saved, rewrite_model) -> None:
    _, path = saved

    def nudge(groups) -> None:
        groups[SAMPLER_GROUP]["theta_dir_raw"].values.flat[0] += 0.01

    rewrite_model(path, nudge, keep=("mp_checksum",))
    with pytest.raises(ModelFileError, match="checksum of the stored arrays"):
        load(path)


def test_edited_in_place_is_refused_by_the_trailer(saved) -> None:
    _, path = saved
    with h5py.File(path, "r+") as f:
        ds = f[f"{SAMPLER_GROUP}/theta_dir_raw"]
        values = ds[...]
        values.flat[0] += 0.01
        ds[...] = values
    with pytest.raises(ModelFileError, match=rf"{path.name}: .*MPSHA256"):
        load(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda v: v + np.nan, rf"group '{SAMPLER_GROUP}' variable 'conc_dir_raw': \d+ value"),
        # finite draws whose derived posterior is not (exp overflows): refused as well
        (lambda v: v + 1e30, r"posterior variable 'conc_dir': .*not finite"),
    ],
    ids=["NaN coordinate", "coordinate giving an infinite concentration"],
)
def test_sampler_coordinates_that_cannot_be_a_fit_are_refused(
    saved, rewrite_model, change, message: str
) -> None:
    _, path = saved

    def edit(groups) -> None:
        raw = groups[SAMPLER_GROUP]["conc_dir_raw"]
        groups[SAMPLER_GROUP]["conc_dir_raw"] = raw.copy(data=change(raw.values))

    rewrite_model(path, edit)
    with pytest.raises(ModelFileError, match=rf"{path.name}: {message}"):
        load(path)


def _set_attr(rewrite_model, path: Path, key: str, value: object) -> None:
    def set_attr(groups) -> None:
        groups["posterior"].attrs[key] = value

    rewrite_model(path, set_attr)


def test_wrong_version(saved, rewrite_model) -> None:
    _, path = saved
    _set_attr(rewrite_model, path, "mp_version", "0.0.0-other")
    with pytest.raises(ModelFileError, match=r"written by motionpatterns 0\.0\.0-other"):
        load(path)


def test_edited_config(saved, rewrite_model) -> None:
    _, path = saved
    with h5py.File(path, "r") as f:
        config = json.loads(f["posterior"].attrs["mp_config"])
    config["model_config"]["conc_log_sd"] = 9.0
    _set_attr(rewrite_model, path, "mp_config", json.dumps(config))
    with pytest.raises(ModelFileError, match=r"model id .*learn the model again"):
        load(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="no such"):
        load(tmp_path / "absent.nc")


@pytest.fixture()
def small(small_model_file: Path, tmp_path: Path) -> Path:
    path = tmp_path / "small.nc"
    shutil.copyfile(small_model_file, path)
    return path


def test_trailer_is_the_sha256_of_the_bytes_before_it(small: Path) -> None:
    data = small.read_bytes()
    body, line = data[:-75], data[-75:]
    assert re.fullmatch(rb"\nMPSHA256 [0-9a-f]{64}\n", line)
    assert line[10:74].decode() == hashlib.sha256(body).hexdigest()
    assert load(small).tasks


def test_damaged_file_is_refused_before_parsing(small: Path, monkeypatch) -> None:
    import motionpatterns.model.io as model_io

    data = bytearray(small.read_bytes())
    data[len(data) // 3] ^= 0x10
    small.write_bytes(bytes(data))

    def never(*args):
        raise AssertionError("a damaged file reached the netCDF reader")

    monkeypatch.setattr(model_io, "read_groups", never)
    with pytest.raises(ModelFileError, match=rf"{small.name}: file checksum \(MPSHA256"):
        load(small)


def test_file_without_trailer_is_refused_with_advice(small: Path) -> None:
    small.write_bytes(small.read_bytes()[:-75])  # as older versions wrote it
    with pytest.raises(ModelFileError, match=rf"{small.name}: no MPSHA256 trailer.*learn"):
        load(small)


def test_not_a_model_file(small: Path) -> None:
    small.write_text("hello\n")
    with pytest.raises(ModelFileError, match="not a motionpatterns model file"):
        load(small)


def test_newer_format_version_is_refused(small: Path, rewrite_model) -> None:
    _set_attr(rewrite_model, small, "mp_format_version", 999)
    with pytest.raises(ModelFileError, match=rf"{small.name}: format version 999 is newer"):
        load(small)


def _posterior(edit):
    def apply(groups) -> None:
        groups["posterior"] = edit(groups["posterior"])

    return apply


def _var(name: str, change):
    def edit(post):
        post = post.copy()
        post[name] = post[name].copy(data=change(post[name].values.copy()))
        return post

    return edit


def _nan_at_one(values):
    values.flat[3] = np.nan
    return values


_EDITS = {
    "zero draws": (lambda p: p.isel(draw=slice(0, 0)), r"no draw"),
    "no chain": (lambda p: p.isel(chain=slice(0, 0)), r"no chain"),
    "NaN theta": (_var("theta_dir", _nan_at_one), r"'theta_dir': 1 value\(s\) are not finite"),
    "inf spread": (
        _var("traj_noise_sd", lambda v: v + np.inf),
        r"'traj_noise_sd': \d+ value\(s\) are not finite",
    ),
    "theta halved": (_var("theta_ori", lambda v: v / 2), r"'theta_ori': .*do not sum to 1"),
    "theta negative": (
        _var("theta_dir", lambda v: np.concatenate([-v[..., :1], v[..., 1:] + 2 * v[..., :1]], -1)),
        r"'theta_dir': probabilities out of \[0, 1\]",
    ),
    "negative concentration": (_var("conc_dir", lambda v: -v), r"'conc_dir': .*positive"),
    "zero spread": (_var("traj_trial_sd", lambda v: 0 * v), r"'traj_trial_sd': .*positive"),
    "phase dropped": (
        lambda p: p.isel(phase=slice(0, -1)),
        r"group 'posterior': labels of 'phase' .* differ from the vocabulary",
    ),
    "phases renamed": (
        lambda p: p.assign_coords(phase=[f"x{k}" for k in range(p.sizes["phase"])]),
        r"group 'posterior': labels of 'phase'",
    ),
    "task repeated": (
        lambda p: p.assign_coords(task=[str(p["task"].values[0])] * p.sizes["task"]),
        r"group 'posterior': labels of 'task' repeat",
    ),
    "posterior without draws dimension": (
        lambda p: p.assign(traj_noise_sd=p["traj_noise_sd"].isel(draw=0)),
        r"'traj_noise_sd': dimensions .* do not start with chain, draw",
    ),
}


@pytest.mark.parametrize("case", list(_EDITS))
def test_values_that_cannot_be_a_fit_are_refused(small: Path, rewrite_model, case: str) -> None:
    edit, message = _EDITS[case]
    rewrite_model(small, _posterior(edit))
    with pytest.raises(ModelFileError, match=rf"{small.name}: .*{message}"):
        load(small)


def test_negative_counts_are_refused(small: Path, rewrite_model) -> None:
    def edit(groups) -> None:
        obs = groups["observed_data"].copy()
        obs["counts_dir"] = -obs["counts_dir"] - 1
        groups["observed_data"] = obs

    rewrite_model(small, edit)
    with pytest.raises(ModelFileError, match=rf"{small.name}: .*'counts_dir': negative counts"):
        load(small)


def test_rewritten_unchanged_file_still_loads(small: Path, rewrite_model) -> None:
    rewrite_model(small, lambda groups: None)
    assert load(small).tasks
