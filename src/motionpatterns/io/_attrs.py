"""Session meta data <-> trial attributes (NetCDF attributes: str or number)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from motionpatterns.io.format import FORMAT_VERSION, REQUIRED_ATTRS

#: meta keys the sync turns into variables or variable attributes
CONSUMED_META = ("phases_true", "clock_offsets_s")
#: trial attributes set by the readers, not copied from meta
DERIVED_ATTRS = ("format_version", "rate_hz", "gaps", "spikes", "json_attrs", "source")
#: attribute naming the attributes that hold JSON text
JSON_ATTRS = "json_attrs"


def _default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def to_json(value: Any) -> str:
    """Compact JSON text of ``value`` (numpy values as numbers, others as text)."""
    return json.dumps(value, default=_default, separators=(",", ":"))


def meta_to_attrs(meta: dict[str, Any]) -> dict[str, Any]:
    """Trial attributes from session meta.

    Strings and numbers are kept; booleans, None, lists and dicts are stored as
    JSON text and listed in the ``json_attrs`` attribute (a JSON list of names).
    ``phases_true`` and ``clock_offsets_s`` and the derived attributes are left out,
    except ``source``.
    """
    attrs: dict[str, Any] = {}
    encoded: list[str] = []
    for k, v in meta.items():
        if k in CONSUMED_META or (k in DERIVED_ATTRS and k != "source"):
            continue
        if k in REQUIRED_ATTRS or k == "source":
            attrs[k] = str(v)
        elif isinstance(v, str):
            attrs[k] = v
        elif isinstance(v, bool | np.bool_) or v is None:
            attrs[k] = to_json(bool(v) if v is not None else None)
            encoded.append(k)
        elif isinstance(v, int | np.integer):
            attrs[k] = int(v)
        elif isinstance(v, float | np.floating):
            attrs[k] = float(v)
        else:
            attrs[k] = to_json(v)
            encoded.append(k)
    if encoded:
        attrs[JSON_ATTRS] = to_json(encoded)
    return attrs


def attrs_to_meta(attrs: dict[str, Any]) -> dict[str, Any]:
    """Session meta from trial attributes: the inverse of :func:`meta_to_attrs`.

    ``rate_hz`` is kept (so that a re-sync uses the same rate); the other derived
    attributes are dropped.
    """
    encoded = set(json.loads(attrs[JSON_ATTRS])) if JSON_ATTRS in attrs else set()
    meta: dict[str, Any] = {}
    for k, v in attrs.items():
        if k in DERIVED_ATTRS and k != "rate_hz":
            continue
        if k in encoded:
            meta[k] = json.loads(v)
        elif isinstance(v, np.integer):
            meta[k] = int(v)
        elif isinstance(v, np.floating):
            meta[k] = float(v)
        elif isinstance(v, np.ndarray):
            meta[k] = v.tolist()
        else:
            meta[k] = v
    return meta


def check_netcdf_attrs(attrs: dict[str, Any], where: str) -> str | None:
    """The name of the first attribute NetCDF cannot store, with the reason, or None."""
    for k, v in attrs.items():
        if isinstance(v, bool | np.bool_):
            return f"attribute '{k}' of {where} is a boolean"
        if isinstance(v, str | int | float | np.integer | np.floating):
            continue
        if isinstance(v, list | tuple | np.ndarray):
            arr = np.asarray(v)
            if arr.ndim == 1 and arr.dtype.kind in "iuf":
                continue
        return f"attribute '{k}' of {where} has type {type(v).__name__}"
    return None


def default_attrs() -> dict[str, Any]:
    """The required trial attributes with their defaults."""
    return {
        "task": "unknown",
        "subject": "unknown",
        "trial_id": "0",
        "format_version": FORMAT_VERSION,
    }
