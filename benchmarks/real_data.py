"""Real recordings from outside the repository as class folders of position CSVs.

    python benchmarks/real_data.py chartraj CharacterTrajectories.rda OUT/   # needs rdata
    python benchmarks/real_data.py balabit Mouse-Dynamics-Challenge/training_files OUT/
    python benchmarks/real_data.py gunpoint aeon/datasets/data/GunPoint OUT/   # train/, test/

Writes ``OUT/CLASS/TRIAL.csv`` (``time,x,y``), the layout ``bench_folder.py`` and
``motionpatterns learn OUT/`` read. The sources (not in this repository, see
``results/real.md``):

* ``chartraj``: the UCI Character Trajectories set as the R package *mfds* stores
  it (GitHub ``Halmaris/mfds``, ``data/CharacterTrajectories.rda``): pen-tip
  velocities at 200 Hz, zero-padded to 205 samples. The padding is stripped
  (leading and trailing samples where both velocities and the pen force are 0)
  and positions are the running sum of the velocities from 0 (units as the set
  normalised them); 40 trials per letter, spread evenly over its samples.
* ``balabit``: the Balabit Mouse Dynamics Challenge (GitHub
  ``balabit/Mouse-Dynamics-Challenge``, ``training_files``): mouse events with
  client timestamps. A movement is a run of plain moves, ended by any other event
  or a pause over 0.3 s; kept with at least 15 samples (repeated timestamps
  dropped), 100 px from start to end, at most 5 s, coordinates on the screen and
  a path at most 1.5 times its straight distance. Its class is the direction of
  start to end in 8 sectors of 45 degrees (N is up the screen). Users 7, 9 and 20
  (the others log a move only every ~110 ms); 40 movements per class, in turn
  over the users, each user's spread evenly over its sessions.
* ``gunpoint``: the UCR GunPoint set as the Python package *aeon* ships it
  (``aeon/datasets/data/GunPoint/GunPoint_{TRAIN,TEST}.ts``): the x coordinate of
  the centroid of an actor's right hand, tracked in video at 30 frames per second
  over 150 frames (5 s), drawing a replica gun from a hip holster, aiming and
  putting it back (``gun``), or pointing a finger (``point``); one female and one
  male actor; each series z-normalised by the archive. Written as ``time,x``
  (the set holds one coordinate: a path along one axis), into ``OUT/train`` (50
  trials) and ``OUT/test`` (150), the archive's split.
"""

from __future__ import annotations

import argparse
import collections
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd

PER_CLASS = 40
#: the Character Trajectories' sampling rate (Hz)
PEN_RATE = 200.0
#: mouse movements: longest pause within one (s), fewest samples, least straight distance
#: (px), longest duration (s), largest path over straight distance, largest coordinate (px)
PAUSE, MIN_SAMPLES, MIN_DISTANCE, MAX_DURATION, MAX_CURL, SCREEN_MAX = (
    0.3,
    15,
    100.0,
    5.0,
    1.5,
    4000,
)
MOUSE_USERS = ("user7", "user9", "user20")
DIRECTIONS = ("E", "NE", "N", "NW", "W", "SW", "S", "SE")


def _spread(items: list, n: int) -> list:
    """At most ``n`` of ``items``, spread evenly over them."""
    if not items:
        return []
    return [
        items[k]
        for k in np.unique(np.round(np.linspace(0, len(items) - 1, min(n, len(items))))).astype(int)
    ]


def _write(folder: Path, name: str, t: np.ndarray, xy: np.ndarray) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    frame = pd.DataFrame({"time": t, **{a: xy[:, j] for j, a in enumerate("xyz"[: xy.shape[1]])}})
    frame.to_csv(folder / f"{name}.csv", index=False, float_format="%.6f")


def chartraj(source: Path, out: Path) -> dict[str, int]:
    """The pen letters of ``source`` (the .rda file) as ``out/LETTER/ctNNNN.csv``."""
    try:
        import rdata
    except ImportError as exc:  # not a dependency of the project
        raise SystemExit(
            "reading the .rda file needs the rdata package: pip install rdata"
        ) from exc
    ct = rdata.read_rda(str(source))["CharacterTrajectories"]
    vx, vy = np.asarray(ct["x"], float), np.asarray(ct["y"], float)  # (205, trial)
    force = np.asarray(ct["pen tip force"], float)
    labels = np.asarray(list(ct["class"]), str)
    counts = {}
    for letter in sorted(set(labels)):
        picked = _spread(list(np.flatnonzero(labels == letter)), PER_CLASS)
        for j in picked:
            live = np.flatnonzero((vx[:, j] != 0) | (vy[:, j] != 0) | (force[:, j] != 0))
            a, b = live[0], live[-1] + 1
            xy = np.vstack([[0.0, 0.0], np.cumsum(np.c_[vx[a:b, j], vy[a:b, j]], axis=0)])
            _write(out / letter, f"ct{j + 1:04d}", np.arange(len(xy)) / PEN_RATE, xy)
        counts[str(letter)] = len(picked)
    return counts


def _moves(frame: pd.DataFrame) -> Iterator[tuple[int, int]]:
    """(first, end) rows of each run of plain mouse moves without a long pause."""
    t = frame["client timestamp"].to_numpy(float)
    move = ((frame["state"] == "Move") & (frame["button"] == "NoButton")).to_numpy()
    start = None
    for i in range(len(frame) + 1):
        ends = i == len(frame) or not move[i] or (start is not None and t[i] - t[i - 1] > PAUSE)
        if ends and start is not None:
            yield start, i
            start = None
        if i < len(frame) and move[i] and start is None:
            start = i


def _direction(xy: np.ndarray) -> str | None:
    """The class of one movement, or None when it is not a roughly aimed one."""
    dx, dy = xy[-1, 0] - xy[0, 0], -(xy[-1, 1] - xy[0, 1])  # screen y grows downward
    straight = np.hypot(dx, dy)
    if straight < MIN_DISTANCE or np.hypot(*np.diff(xy, axis=0).T).sum() > MAX_CURL * straight:
        return None
    return DIRECTIONS[int(((np.degrees(np.arctan2(dy, dx)) % 360 + 22.5) % 360) // 45)]


def balabit(source: Path, out: Path) -> dict[str, int]:
    """The pointing movements of ``source`` (``training_files``) as ``out/DIR/ID.csv``."""
    found: dict[str, dict[str, list]] = collections.defaultdict(
        lambda: collections.defaultdict(list)
    )
    for user in MOUSE_USERS:
        for session in sorted((source / user).glob("session_*")):
            frame = pd.read_csv(session)
            for a, b in _moves(frame):
                seg = frame.iloc[a:b][["client timestamp", "x", "y"]]
                seg = seg.drop_duplicates("client timestamp", keep="last")
                t = seg["client timestamp"].to_numpy(float)
                xy = seg[["x", "y"]].to_numpy(float)
                if len(t) < MIN_SAMPLES or t[-1] - t[0] > MAX_DURATION:
                    continue
                if (xy < 0).any() or (xy > SCREEN_MAX).any():
                    continue
                d = _direction(xy)
                if d is not None:
                    name = f"{user}_s{session.name.split('_')[1]}_r{a}"
                    found[d][user].append((name, t - t[0], xy))
    counts = {}
    for d in DIRECTIONS:
        queues = {u: _spread(v, PER_CLASS) for u, v in sorted(found[d].items())}
        chosen: list = []
        while len(chosen) < PER_CLASS and any(queues.values()):
            for u in sorted(queues):
                if queues[u] and len(chosen) < PER_CLASS:
                    chosen.append(queues[u].pop(0))
        for name, t, xy in chosen:
            _write(out / d, name, t, xy)
        counts[d] = len(chosen)
    return counts


#: GunPoint: the video's frame rate (Hz) and the archive's class labels
GUNPOINT_RATE = 30.0
GUNPOINT_CLASSES = {"1": "gun", "2": "point"}


def gunpoint(source: Path, out: Path) -> dict[str, int]:
    counts: collections.Counter[str] = collections.Counter()
    for split in ("train", "test"):
        text = (source / f"GunPoint_{split.upper()}.ts").read_text()
        rows = [r for r in text.splitlines() if r.strip() and not r.startswith(("#", "@"))]
        for k, row in enumerate(rows):
            values, label = row.rsplit(":", 1)
            x = np.array([float(v) for v in values.split(",")])
            t = np.arange(x.size) / GUNPOINT_RATE
            name = GUNPOINT_CLASSES[label.strip()]
            _write(out / split / name, f"gp{split}{k:03d}", t, x[:, None])
            counts[f"{split}/{name}"] += 1
    return dict(counts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("kind", choices=("chartraj", "balabit", "gunpoint"))
    ap.add_argument(
        "source", type=Path, help="the .rda file, the training_files folder, or GunPoint's folder"
    )
    ap.add_argument("out", type=Path, help="the folder of class folders to write")
    args = ap.parse_args(argv)
    convert = {"chartraj": chartraj, "balabit": balabit, "gunpoint": gunpoint}[args.kind]
    counts = convert(args.source, args.out)
    print(f"{sum(counts.values())} trials of {len(counts)} classes: {counts}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
