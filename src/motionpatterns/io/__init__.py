"""Reading, writing and synchronising recordings (one xarray.Dataset per trial)."""

from __future__ import annotations

from motionpatterns.io.lasa import export_lasa, lasa_arrays, lasa_shapes, load_lasa
from motionpatterns.io.load import export_csv, load_any, load_session, session_from_trial
from motionpatterns.io.netcdf import load_trial, load_trials, save_trial, save_trials
from motionpatterns.io.positions import read_position_csv, write_position_csv
from motionpatterns.io.session import Session
from motionpatterns.io.session_io import read_session, write_session
from motionpatterns.io.sync import sync_session
from motionpatterns.io.truth import phase_truth_variables, phases_from_truth
from motionpatterns.io.tslearn import from_tslearn, to_tslearn

__all__ = [
    "Session",
    "export_csv",
    "export_lasa",
    "from_tslearn",
    "lasa_arrays",
    "lasa_shapes",
    "load_any",
    "load_lasa",
    "load_session",
    "load_trial",
    "load_trials",
    "phase_truth_variables",
    "phases_from_truth",
    "read_position_csv",
    "read_session",
    "save_trial",
    "save_trials",
    "session_from_trial",
    "sync_session",
    "to_tslearn",
    "write_position_csv",
    "write_session",
]
