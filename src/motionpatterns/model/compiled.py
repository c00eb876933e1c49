"""The model compiled for nutpie, from PyTensor's Numba cache on disk.

``nutpie.compile_pymc_model`` compiles the log density with PyTensor's Numba
backend and then wraps it in a Numba C callback. Two things made that cost 30-60 s
in every new process, even with PyTensor's compile cache on disk:

* ``scipy.special.psi`` (the gradient of ``gammaln`` in the Dirichlet-multinomial)
  is reached through a function pointer, which Numba cannot cache, so PyTensor
  cached none of the log density's graph. :func:`digamma` is a pure Numba
  digamma registered for PyTensor's ``Psi``, so the whole graph is cached.
* nutpie's C callback reads the data through closures that Numba cannot cache
  either, and compiling it pulls the whole graph through LLVM again. The callback
  here is generated source that reads the sizes and the data from one ``int64``
  table (each array's address, then its shape) and is cached under a key made of that
  source and the graph's own cache key.

With both cached, a process that fits a model of a structure and sizes it has
fitted before (the same parts, phases, classes and number of trials; the data
and the samples per trial may differ) loads the sampler in about 3 s. The first
compile of a structure on a machine still takes about a minute.
"""

from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import itertools
import math
import threading
from typing import Any

import numba
import numpy as np
from nutpie.compile_pymc import CompiledPyMCModel

__all__ = ["CachedCompiledModel", "compile_model", "digamma"]

_CACHE_VERSION = "1"


def _digamma_py(x: float) -> float:
    """Digamma of a real number: reflection, recurrence to x >= 10, asymptotic series.

    The series is summed to the x^-14 term, whose neighbour is below 1e-16 of
    the value at x = 10.
    """
    x = float(x)
    if math.isnan(x):
        return math.nan
    result = 0.0
    if x <= 0.0:
        if x == math.floor(x):
            return -math.inf if x == 0.0 else math.nan
        result = -math.pi / math.tan(math.pi * x)
        x = 1.0 - x
    while x < 10.0:
        result -= 1.0 / x
        x += 1.0
    f = 1.0 / (x * x)
    series = f * (
        -1.0 / 12.0
        + f
        * (
            1.0 / 120.0
            + f
            * (
                -1.0 / 252.0
                + f * (1.0 / 240.0 + f * (-1.0 / 132.0 + f * (691.0 / 32760.0 + f * (-1.0 / 12.0))))
            )
        )
    )
    return result + math.log(x) - 0.5 / x + series


digamma = numba.njit(cache=True)(_digamma_py)
"""Numba digamma (matches ``scipy.special.psi`` to about 1e-15 relative)."""


def _register_digamma() -> None:
    from pytensor.link.numba.dispatch.basic import register_funcify_and_cache_key
    from pytensor.link.numba.dispatch.scalar import scalar_op_cache_key
    from pytensor.scalar.math import Psi

    @register_funcify_and_cache_key(Psi)
    def numba_funcify_psi(op: Any, node: Any, **kwargs: Any) -> tuple[Any, str]:
        return digamma, f"{scalar_op_cache_key(op)}_motionpatterns_digamma_{_CACHE_VERSION}"


_register_digamma()


@numba.extending.intrinsic
def _as_pointer(typingctx: Any, address: Any) -> Any:
    """A void pointer from an integer address."""
    from numba.core import cgutils, types

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return types.voidptr(address), codegen


def _table(n_dim: int, n_out: int, arrays: list[np.ndarray]) -> np.ndarray:
    """The callbacks' view of the sizes and the data, one ``int64`` per cell.

    The number of free and of expanded values, then each data array's address
    and shape.
    """
    cells: list[int] = [n_dim, n_out]
    for a in arrays:
        cells.append(a.ctypes.data)
        cells.extend(int(s) for s in a.shape)
    return np.asarray(cells, dtype=np.int64)


def _callback(kind: str, inner: Any, arrays: dict[str, np.ndarray], used: list[str]) -> Any:
    """Compile (or load from the cache) one C callback nutpie calls.

    ``inner`` takes the point, then the data arrays named in ``used``;
    ``arrays`` are all the data, in table order. Only ranks and dtypes are
    literals of the source; the sizes are read from the table.
    """
    from pytensor.link.numba.cache import CACHED_SRC_FUNCTIONS, compile_numba_function_src

    offsets, cursor = {}, 2
    for name, a in arrays.items():
        offsets[name] = cursor
        cursor += 1 + a.ndim
    lines = []
    for i, name in enumerate(used):
        a, at = arrays[name], offsets[name]
        shape = "".join(f"table[{at + 1 + k}], " for k in range(a.ndim))
        dtype = "np.bool_" if a.dtype == np.bool_ else f"np.{a.dtype.name}"
        lines.append(f"    a{i} = carray(as_pointer(table[{at}]), ({shape}), {dtype})")
    args = ", ".join(["x", *(f"a{i}" for i in range(len(used)))])
    table = [f"    table = carray(user_data_, ({cursor},), np.int64)"]
    ptr = numba.types.CPointer(numba.types.double)
    if kind == "logp":
        src = [
            "def motionpatterns_logp(dim, x_, out_, logp_, user_data_):",
            *table,
            "    if dim != table[0]:",
            "        return -1",
            "    x = carray(x_, (table[0],))",
            "    out = carray(out_, (table[0],))",
            "    logp = carray(logp_, ())",
            *lines,
            "    try:",
            f"        logp_val, grad = inner({args})",
            "    except Exception:",
            "        return 1",
            "    logp[()] = logp_val",
            "    out[...] = grad",
            "    if not np.all(np.isfinite(out)):",
            "        return 3",
            "    if not np.isfinite(logp_val):",
            "        return 4",
            "    return 0",
        ]
        sig = numba.types.int64(numba.types.uint64, ptr, ptr, ptr, numba.types.voidptr)
    else:
        src = [
            "def motionpatterns_expand(dim, expanded, x_, out_, user_data_):",
            *table,
            "    if dim != table[0] or expanded != table[1]:",
            "        return -1",
            "    x = carray(x_, (table[0],))",
            "    out = carray(out_, (table[1],))",
            *lines,
            "    try:",
            f"        (values,) = inner({args})",
            "    except Exception:",
            "        return -2",
            "    out[...] = values",
            "    return 0",
        ]
        sig = numba.types.int64(
            numba.types.uint64, numba.types.uint64, ptr, ptr, numba.types.voidptr
        )
    text = "\n".join(src) + "\n"
    inner_key = CACHED_SRC_FUNCTIONS.get(getattr(inner, "py_func", None))
    key = None
    if inner_key is not None:
        key_text = "\n".join([text, str(inner_key), numba.__version__, _CACHE_VERSION, str(sig)])
        key = hashlib.sha256(key_text.encode()).hexdigest()
    env = {
        "__name__": __name__,
        "np": np,
        "carray": numba.carray,
        "as_pointer": _as_pointer,
        "inner": inner,
    }
    name = src[0].split("(", 1)[0].removeprefix("def ")
    py_func = compile_numba_function_src(text, name, env, cache_key=key)
    return numba.cfunc(sig, cache=key is not None)(py_func)


def _flat_names(shape_info: tuple[list, list, list], value_names: set[str]) -> list[str]:
    """nutpie's names of the unconstrained parameters: ``name_i.j`` per entry."""
    flat = []
    for base, _, shape in zip(*shape_info, strict=True):
        if base not in value_names:
            continue
        for idx in itertools.product(*[range(n) for n in shape]):
            flat.append(f"{base}_{'.'.join(map(str, idx))}" if idx else base)
    return flat


class _Layout:
    """What a compiled model keeps of its PyMC model: functions, callbacks and sizes.

    The model's shared variables (data containers and dim lengths) are set to a
    data set's values, under a lock, whenever its initial point is drawn; the
    compiled callbacks read the data from the table instead.
    """

    def __init__(self, model: Any) -> None:
        import pytensor
        import pytensor.tensor as pt
        from pymc.initial_point import make_initial_point_fn
        from pymc.pytensorf import compile as compile_pymc

        free = list(model.free_RVs)
        value_vars = [model.rvs_to_values[v] for v in free]
        logp = model.logp()
        rewrites = ["canonicalize", "stabilize"]
        if not model.check_bounds:
            rewrites.append("local_remove_check_parameter")
        logp = pytensor.graph.rewrite_graph(logp, include=rewrites)
        grads = pytensor.gradient.grad(logp, value_vars)
        grad = pt.concatenate([pt.as_tensor(g).ravel() for g in grads])
        # the point is cut into the free variables by their sizes as constants: with
        # symbolic sizes PyTensor's rewrites order the shape arithmetic differently
        # in every process, and the cache key with it
        point = model.initial_point()
        free_shapes = [tuple(np.shape(point[vv.name])) for vv in value_vars]
        self.n_dim = sum(math.prod(sh) for sh in free_shapes)
        joined = pt.TensorType("float64", shape=(self.n_dim,))("_unconstrained_point")
        replace, start = {}, 0
        for vv, shape in zip(value_vars, free_shapes, strict=True):
            size = math.prod(shape)
            replace[vv] = joined[start : start + size].reshape(shape).astype(vv.dtype)
            start += size
        logp, grad = pytensor.clone_replace([logp, grad], replace)
        with model:
            self.logp_fn = compile_pymc((joined,), (logp, grad), mode="NUMBA")
        self.free_names = [v.name for v in value_vars]
        remaining = [v for v in model.unobserved_value_vars if v.name not in self.free_names]
        expanded = pt.concatenate([joined, *[pt.as_tensor(v).ravel() for v in remaining]])
        expanded = pytensor.clone_replace(expanded, replace)
        with model:
            self.expand_fn = compile_pymc((joined,), [expanded], mode="NUMBA")
        rest_shapes = pytensor.function(
            value_vars,
            [pt.as_tensor(v).shape for v in remaining],
            mode="FAST_COMPILE",
            on_unused_input="ignore",
        )(*[point[n] for n in self.free_names])
        shapes = [*free_shapes, *(tuple(int(n) for n in sh) for sh in rest_shapes)]
        names = [*self.free_names, *(v.name for v in remaining)]
        slices, start = [], 0
        for shape in shapes:
            slices.append(slice(start, start + math.prod(shape)))
            start += math.prod(shape)
        self.n_out = start
        self.shape_info = (names, slices, shapes)
        self.flat_names = _flat_names(self.shape_info, {v.name for v in model.value_vars})

        self.lock = threading.Lock()
        self.shared_vars: dict[str, Any] = {}
        for var in [
            *self.logp_fn.get_shared(),
            *self.expand_fn.get_shared(),
            *model.dim_lengths.values(),
            *model.data_vars,
        ]:
            if var.name in self.shared_vars and self.shared_vars[var.name] is not var:
                raise ValueError(f"shared variables must have unique names: {var.name}")
            self.shared_vars[var.name] = var
        used = [*self.logp_fn.get_shared(), *self.expand_fn.get_shared()]
        self.order = tuple(dict.fromkeys(v.name for v in used))
        self.init_fn = make_initial_point_fn(
            model=model,
            jitter_rvs=set(model.free_RVs),
            default_strategy="support_point",
            return_transformed=True,
        )
        self.dims = model.named_vars_to_dims
        self.coords = dict(model.coords)
        arrays = self._arrays(self.values())
        self.logp_c, self.expand_c = (
            _callback(kind, fn.vm.jit_fn, arrays, [v.name for v in fn.get_shared()])
            for kind, fn in (("logp", self.logp_fn), ("expand", self.expand_fn))
        )

    def values(self) -> dict[str, np.ndarray]:
        """The shared variables' current values."""
        out = {}
        for name, var in self.shared_vars.items():
            value = np.array(var.get_value(), order="C", copy=True)
            value.flags.writeable = False
            out[name] = value
        return out

    def _arrays(self, shared: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {n: shared[n] for n in self.order}

    def instantiate(self, shared: dict[str, np.ndarray], coords: dict[str, Any]) -> Any:
        """The compiled model on these data (values of every shared variable)."""
        import pandas as pd

        nut_coords = {}
        for name, vals in coords.items():
            if vals is None:
                vals = range(int(shared[name])) if name in shared else []
            nut_coords[name] = pd.Index(vals)
        nut_coords["unconstrained_parameter"] = pd.Index(self.flat_names)

        def initial_point(seed: int | None = None) -> np.ndarray:
            # the initial point depends on data (e.g. which trial coefficients are
            # non-centred), read from the model's shared variables
            with self.lock:
                for name, var in self.shared_vars.items():
                    var.set_value(np.array(shared[name]))
                point = self.init_fn(seed)
            return np.concatenate([np.zeros(0), *(np.ravel(point[n]) for n in self.free_names)])

        names, _, shapes = self.shape_info
        return CachedCompiledModel(
            dims=self.dims,
            _n_dim=self.n_dim,
            _coords=nut_coords,
            _shapes=dict(zip(names, shapes, strict=True)),
            compiled_logp_func=self.logp_c,
            compiled_expand_func=self.expand_c,
            initial_point_func=initial_point,
            shared_data=shared,
            user_data=_table(self.n_dim, self.n_out, list(self._arrays(shared).values())),
            n_expanded=self.n_out,
            shape_info=self.shape_info,
            logp_func=self.logp_fn,
            expand_func=self.expand_fn,
            layout=self,
        )


@dataclasses.dataclass(frozen=True)
class CachedCompiledModel(CompiledPyMCModel):
    """nutpie's compiled PyMC model, its data read through the table of :func:`_table`."""

    layout: Any = None

    def with_data(
        self, coords: dict[str, Any] | None = None, **updates: Any
    ) -> CachedCompiledModel:
        """The same compiled model on other data of the same sizes.

        ``updates`` are new values of the model's data containers (the number of
        samples per trial may differ: it is not a size of the compiled graph);
        ``coords`` new coordinate labels, for the draws.
        """
        shared = dict(self.shared_data)
        for name, value in updates.items():
            if name not in shared:
                raise KeyError(f"Unknown shared variable: {name}")
            old = shared[name]
            new = np.array(value, dtype=old.dtype, order="C", copy=True)
            if new.ndim != old.ndim:
                raise ValueError(f"Shared variable {name} must have rank {old.ndim}")
            new.flags.writeable = False
            shared[name] = new
        merged = dict(self.layout.coords)
        for name, vals in (coords or {}).items():
            merged[name] = vals
            if name in shared:
                shared[name] = np.asarray(len(vals), dtype=shared[name].dtype)
        return self.layout.instantiate(shared, merged)

    def point_logp(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """Log density and gradient at a flat unconstrained point, through the C callback."""
        proto = ctypes.CFUNCTYPE(
            ctypes.c_int64,
            ctypes.c_uint64,
            ctypes.POINTER(ctypes.c_double),
            ctypes.POINTER(ctypes.c_double),
            ctypes.POINTER(ctypes.c_double),
            ctypes.c_void_p,
        )
        fn = proto(self.compiled_logp_func.address)
        x = np.ascontiguousarray(x, dtype=np.float64)
        out, logp = np.zeros_like(x), np.zeros(())
        dbl = ctypes.POINTER(ctypes.c_double)
        code = fn(
            x.size,
            x.ctypes.data_as(dbl),
            out.ctypes.data_as(dbl),
            logp.ctypes.data_as(dbl),
            self.user_data.ctypes.data,
        )
        if code != 0:
            raise FloatingPointError(f"the log density failed at this point (code {code})")
        return float(logp), out


def compile_model(model: Any) -> CachedCompiledModel:
    """Compile a PyMC model for ``nutpie.sample``, reusing PyTensor's Numba cache.

    A drop-in for ``nutpie.compile_pymc_model(model)`` (Numba backend) whose
    compiled code is cached on disk under PyTensor's ``base_compiledir``: a
    process with a model of the same structure and sizes loads it instead of
    compiling, and ``with_data`` runs it on other data of those sizes.
    """
    layout = _Layout(model)
    return layout.instantiate(layout.values(), layout.coords)
