"""Dimension, coordinate and variable names used throughout motionpatterns.

Every xarray object of the project addresses its axes through these names, never
by position. ``chain``, ``draw`` and ``sample`` belong to ArviZ and are repeated
here only so that the whole vocabulary is visible in one place.
"""

from __future__ import annotations

# -- dimensions ---------------------------------------------------------------
TIME = "time"  #: seconds from the trial start on the common (merged) timeline
NTIME = "ntime"  #: normalised time in [0, 1] after DTW alignment
TRIAL = "trial"  #: one demonstration
OBS = "obs"  #: samples of many trials, one trial after another (corpus store, model data)
FINGER = "finger"  #: fingertip trackers (thumb, index, middle, ring)
AXIS = "axis"  #: Cartesian axis (x, y, z) of the tracker frame
ANGLE = "angle"  #: Euler angles of a 6-DoF sensor (azimuth, elevation, roll)
REGION = "region"  #: tactile regions of the hand
JOINT = "joint"  #: the 22 bend sensors of the data glove
PHASE = "phase"  #: action phases (reach, load, lift, ...)
DIRECTION = "direction"  #: movement-direction classes
ORIENTATION = "orientation"  #: hand-orientation classes
TASK = "task"  #: task goals G
SEGMENT = "segment"  #: sub-segments of a phase for the piecewise regression
STEP = "step"  #: samples of a path resampled at a fixed arc-length step
CHAIN = "chain"  #: ArviZ
DRAW = "draw"  #: ArviZ
SAMPLE = "sample"  #: ArviZ (stacked chain x draw)
#: InferenceData group of a NUTS fit's sampler coordinates (its posterior is derived from them)
SAMPLER_GROUP = "unconstrained_posterior"

# -- coordinate values --------------------------------------------------------
AXES_3D = ("x", "y", "z")
AXES_2D = ("x", "y")
ANGLES = ("azimuth", "elevation", "roll")
FINGERS = ("thumb", "index", "middle", "ring")
REGIONS = ("thumb", "index", "middle", "ring", "little", "palm")
#: CyberGlove II, 22-sensor model
JOINTS = (
    "thumb_rotation",
    "thumb_mcp",
    "thumb_ip",
    "thumb_index_abduction",
    "index_mcp",
    "index_pip",
    "index_dip",
    "middle_mcp",
    "middle_pip",
    "middle_dip",
    "middle_index_abduction",
    "ring_mcp",
    "ring_pip",
    "ring_dip",
    "ring_middle_abduction",
    "little_mcp",
    "little_pip",
    "little_dip",
    "little_ring_abduction",
    "palm_arch",
    "wrist_pitch",
    "wrist_yaw",
)

# -- data variables of a trial ------------------------------------------------
FINGER_POSITION = "finger_position"  #: (time, finger, axis) inches
FINGER_ORIENTATION = "finger_orientation"  #: (time, finger, angle) degrees
TACTILE_FORCE = "tactile_force"  #: (time, region) newtons
GLOVE_FLEXURE = "glove_flexure"  #: (time, joint) degrees
OBJECT_POSITION = "object_position"  #: (time, axis) inches
OBJECT_ORIENTATION = "object_orientation"  #: (time, angle) degrees
POSITION = "position"  #: (time, axis) position-only trajectories, any unit
PHASE_TRUE = "phase_true"  #: (time,) integer code of the true phase (simulator)
PHASE_START_TRUE = "phase_start_true"  #: (phase,) seconds
PHASE_END_TRUE = "phase_end_true"  #: (phase,) seconds

FILLED_SUFFIX = "_filled"  #: (time,) bool: value interpolated across a short gap
SPIKE_SUFFIX = "_spike"  #: (time,) bool: sample replaced after a distortion spike
