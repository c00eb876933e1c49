"""Multi-sensor sessions: one stream per sensor, each on its own clock.

A :class:`Session` is what a recording (or the simulator) produces before the
streams are merged onto one timeline by :func:`motionpatterns.io.sync.sync_session`.
On disk a session is a folder with one CSV per sensor (``fingers.csv``,
``object.csv``, ``tactile.csv``, ``glove.csv``; columns from
:data:`motionpatterns.io.format.SENSORS`) and a ``session.json`` with ``meta``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import pandas as pd


@dataclass
class Session:
    """Raw streams of one trial.

    Attributes
    ----------
    streams : dict of str to pandas.DataFrame
        Sensor name (a key of ``SENSORS``) to a frame whose first column is
        ``time`` (seconds on that sensor's clock) followed by the sensor's
        columns (``Sensor.columns()``). Dropped samples are missing rows or NaN
        cells.
    meta : dict
        ``task``, ``subject``, ``trial_id`` (str); optional ``phases_true`` (list
        of ``{"name", "start", "end"}`` in seconds of true time from the trial
        start), ``clock_offsets_s`` (dict sensor -> offset of that sensor's clock
        measured by NTP, seconds; the sync subtracts it), and any other JSON
        values, which are kept as trial attributes.
    """

    streams: dict[str, pd.DataFrame]
    meta: dict[str, Any] = field(default_factory=dict)
