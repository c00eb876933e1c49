"""Settings files: the pipeline's and the model's sections, from JSON or a shipped preset.

A settings file (``learn --config FILE.json``) is a JSON object of sections,
:data:`CONFIG_SECTIONS`: ``segment``, ``features``, ``frame`` and ``align`` set
the pipeline (:data:`motionpatterns.pipeline.DEFAULT_CONFIG`), ``model`` the
hierarchical model (:data:`motionpatterns.model.config.DEFAULT_MODEL_CONFIG`).
Every error names the file (or preset) and the ``section.key``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from motionpatterns.errors import InputError
from motionpatterns.io.text import read_text

#: sections of a settings file: the pipeline's and the model's
CONFIG_SECTIONS = ("segment", "features", "frame", "align", "model")


def read_settings(
    path: str | Path | None = None, preset: str | None = None
) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
    """Pipeline settings and model settings from a JSON file or a shipped preset.

    Parameters
    ----------
    path : str or Path, optional
        A JSON file of sections (:data:`CONFIG_SECTIONS`), as ``learn --config``.
    preset : str, optional
        The name of a preset that ships with the package (:mod:`motionpatterns.presets`).

    Returns
    -------
    (dict or None, dict or None)
        The pipeline sections (checked by :func:`motionpatterns.pipeline.merge_config`)
        and the ``model`` section; ``(None, None)`` without a file or a preset.

    Raises
    ------
    InputError
        Naming the file (or preset) and the ``section.key`` of a bad setting.
    """
    if path is None and preset is None:
        return None, None
    from motionpatterns.pipeline import merge_config
    from motionpatterns.presets import preset_text

    if preset is not None:
        text, where = preset_text(preset), f"preset {preset}"
    else:
        assert path is not None
        where = str(path)
        try:
            text = read_text(Path(path))
        except OSError as exc:
            raise InputError(f"cannot read: {exc.strerror or exc}", path=path) from exc
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg}", path=where, line=exc.lineno) from exc
    if not isinstance(doc, dict):
        raise InputError("must be a JSON object of sections", path=where)
    extra = sorted(set(doc) - set(CONFIG_SECTIONS))
    if extra:
        raise InputError(
            f"unknown section; known: {', '.join(CONFIG_SECTIONS)}", path=where, field=extra[0]
        )
    for name, section in doc.items():
        if not isinstance(section, dict):
            raise InputError("must be a JSON object", path=where, field=name)
    pipeline = {k: v for k, v in doc.items() if k != "model"}
    try:
        merge_config(pipeline)
    except InputError as exc:
        raise InputError(exc.problem, path=where, field=exc.field) from exc
    check_model_settings(doc.get("model"), where)
    return pipeline, doc.get("model")


def check_model_settings(model: dict[str, Any] | None, where: str) -> None:
    """InputError naming ``where`` for an unknown key or a value unlike its default's type.

    Names (``continuity``, ``likelihood``, ...) are checked when the model is built.
    """
    from motionpatterns.model.config import DEFAULT_MODEL_CONFIG, MODEL_CHOICES

    for key, value in (model or {}).items():
        field = f"model.{key}"
        if key not in DEFAULT_MODEL_CONFIG:
            known = ", ".join(DEFAULT_MODEL_CONFIG)
            raise InputError(f"unknown key; known: {known}", path=where, field=field)
        default = DEFAULT_MODEL_CONFIG[key]
        if isinstance(default, str):
            choices = MODEL_CHOICES.get(key, ())
            ok = isinstance(value, str) and (not choices or value in choices)
            wanted = f"one of {', '.join(choices)}" if choices else "a string"
        elif isinstance(default, int):
            ok = isinstance(value, int) and not isinstance(value, bool) and value >= 1
            wanted = "a positive integer"
        else:  # a location (``*_mu``) is any number, a scale or shape a positive one
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            ok = ok and math.isfinite(value)
            if key.endswith("_mu"):
                wanted = "a finite number"
            else:
                ok, wanted = ok and value > 0, "a positive number"
        if not ok:
            raise InputError(f"must be {wanted}, got {value!r}", path=where, field=field)
