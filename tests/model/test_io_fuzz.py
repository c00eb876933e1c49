"""Fuzzing the model reader: a mutated model file loads or is refused, never anything else.

Damaged bytes (bit flips, cuts, bytes added, removed or zeroed) must be refused
by the MPSHA256 trailer before any parsing. Edits that recompute every hash
(:func:`tests.conftest._rewrite_model`) reach the netCDF parser and the checks
of the values. Every file is loaded by one worker process, so a load that hung
would be caught by a timeout instead of hanging the test run.
"""

from __future__ import annotations

import os
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytestmark = pytest.mark.slow

#: longest a single load may take before it counts as a hang (seconds)
LOAD_TIMEOUT_S = 10.0
_WORKER = r"""
import sys
from motionpatterns.errors import ModelFileError
from motionpatterns.model import load
for path in sys.argv[1:]:  # what a first good load imports (ArviZ, ...) is not timed
    load(path)
print("ready", flush=True)
for line in sys.stdin:
    try:
        load(line.rstrip("\n"))
        out = "ok"
    except ModelFileError as exc:
        out = "refused" if "\n" not in str(exc) else "multi-line message"
    except BaseException as exc:
        out = "other " + type(exc).__name__ + ": " + str(exc).replace("\n", " ")[:300]
    print(out, flush=True)
"""


class Loader:
    """A worker process that loads model files and answers how each load ended."""

    def __init__(self, warm_up: Path) -> None:
        self.warm_up = warm_up  # a good file, loaded once before the timed loads
        self.proc: subprocess.Popen[str] | None = None
        self.counts: dict[str, int] = {}
        self.parsed = 0

    def _start(self) -> subprocess.Popen[str]:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "OPENBLAS_NUM_THREADS": "1"}
        proc = subprocess.Popen(
            [sys.executable, "-c", _WORKER, str(self.warm_up)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        assert self._answer(proc, 120.0) == "ready"
        return proc

    @staticmethod
    def _answer(proc: subprocess.Popen[str], timeout: float) -> str | None:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], timeout)
        return proc.stdout.readline().strip() if ready else None

    def __call__(self, path: Path) -> tuple[str, float]:
        if self.proc is None or self.proc.poll() is not None:
            self.proc = self._start()
        assert self.proc.stdin is not None
        t0 = time.perf_counter()
        self.proc.stdin.write(f"{path}\n")
        self.proc.stdin.flush()
        answer = self._answer(self.proc, LOAD_TIMEOUT_S)
        took = time.perf_counter() - t0
        if answer is None:
            self.close()
            answer = f"hang (no answer in {LOAD_TIMEOUT_S:.0f} s)"
        self.counts[answer.split(":")[0]] = self.counts.get(answer.split(":")[0], 0) + 1
        return answer, took

    def close(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None


@pytest.fixture(scope="module")
def loader(small_model_file: Path):
    worker = Loader(small_model_file)
    yield worker
    worker.close()
    print(f"\nfuzzed model loads: {worker.counts}")


class Original:
    """The bytes of the small model file (a short repr in Hypothesis reports)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.data = path.read_bytes()

    def __repr__(self) -> str:
        return f"Original({self.path.name}, {len(self.data)} bytes)"


@pytest.fixture(scope="module")
def original(small_model_file: Path) -> Original:
    return Original(small_model_file)


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def _flip(data: bytearray, offsets: list[int], bits: list[int]) -> None:
    for k, bit in zip(offsets, bits, strict=False):
        data[k % len(data)] ^= 1 << bit


def _mutations(size: int):
    offset = st.integers(0, size - 1)
    return st.one_of(
        st.tuples(
            st.just("flip"),
            st.lists(offset, min_size=1, max_size=40),
            st.lists(st.integers(0, 7), min_size=40, max_size=40),
        ),
        st.tuples(st.just("truncate"), offset),
        st.tuples(st.just("append"), st.binary(min_size=1, max_size=200)),
        st.tuples(st.just("remove"), offset, st.integers(1, 4096)),
        st.tuples(st.just("insert"), offset, st.binary(min_size=1, max_size=64)),
        st.tuples(st.just("zero"), offset, st.integers(1, 4096)),
    )


def mutate(data: bytes, mutation: tuple) -> bytes:
    """``data`` changed by one mutation drawn from :func:`_mutations`."""
    kind, *args = mutation
    out = bytearray(data)
    if kind == "flip":
        _flip(out, args[0], args[1])
    elif kind == "truncate":
        del out[args[0] % len(out) :]
    elif kind == "append":
        out += args[0]
    elif kind == "remove":
        start = args[0] % len(out)
        del out[start : start + args[1]]
    elif kind == "insert":
        out[args[0] % len(out) : args[0] % len(out)] = args[1]
    elif kind == "zero":
        start = args[0] % len(out)
        end = min(len(out), start + args[1])
        out[start:end] = bytes(end - start)
    return bytes(out)


@settings(
    max_examples=600,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(data=st.data())
def test_damaged_model_file_is_refused(loader, original, fuzz_dir, data) -> None:
    mutated = mutate(original.data, data.draw(_mutations(len(original.data)), label="mutation"))
    path = fuzz_dir / "damaged.nc"
    path.write_bytes(mutated)
    answer, took = loader(path)
    assert answer == ("ok" if mutated == original.data else "refused"), answer
    assert took < LOAD_TIMEOUT_S


def _edit(group: str, index: int, kind: str, value: float):
    """An edit of the variable ``index`` of ``group`` (for the rewrite helper)."""

    def edit(groups) -> None:
        ds = groups[group].copy()
        names = sorted(str(v) for v in ds.data_vars)
        name = names[index % len(names)]
        da = ds[name]
        if kind == "labels":
            dim = da.dims[index % da.ndim] if da.ndim else None
            if dim is not None and dim in ds.coords:
                ds = ds.assign_coords({dim: [f"x{k}" for k in range(ds.sizes[dim])]})
        elif kind == "subset":
            dim = da.dims[index % da.ndim] if da.ndim else None
            if dim is not None:
                ds = ds.isel({dim: slice(0, int(value) % (ds.sizes[dim] + 1))})
        elif kind == "attr" and ds.attrs:
            ds.attrs[sorted(ds.attrs)[index % len(ds.attrs)]] = repr(value)
        elif da.dtype.kind in "fiu":
            values = da.values.astype(float)
            if kind == "set":
                values.flat[index % max(values.size, 1)] = value
            elif kind == "scale":
                values = values * value
            with np.errstate(invalid="ignore", over="ignore"):  # NaN or 1e300 as an integer
                ds[name] = da.copy(data=values.astype(da.dtype))
        groups[group] = ds

    return edit


@settings(
    max_examples=100,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    group=st.sampled_from(["posterior", "observed_data", "constant_data"]),
    index=st.integers(0, 50),
    kind=st.sampled_from(["set", "scale", "labels", "subset", "attr"]),
    value=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True, width=32),
        st.sampled_from([0.0, -1.0, 1.0, 2.0, 1e300]),
    ),
)
def test_edited_model_file_loads_or_is_refused(
    loader, original, fuzz_dir, rewrite_model, group, index, kind, value
) -> None:
    # every hash recomputed: the parser and the checks of the values see the edit
    path = fuzz_dir / "edited.nc"
    path.write_bytes(original.data)
    try:
        rewrite_model(path, _edit(group, index, kind, value))
    except (ValueError, OverflowError, TypeError):
        return  # an edit xarray or netCDF cannot write
    answer, took = loader(path)
    assert answer in ("ok", "refused"), answer
    assert took < LOAD_TIMEOUT_S
