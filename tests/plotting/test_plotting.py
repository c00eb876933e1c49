"""Figures of motionpatterns.plotting: axes, labels, legends and PNG output."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure

from motionpatterns import dims
from motionpatterns.errors import InputError
from motionpatterns.features import (
    direction_vocabulary,
    relevance_table,
    relevant_points,
    trial_features,
)
from motionpatterns.io import load_any
from motionpatterns.io.format import position_trial
from motionpatterns.phases.segment import segment
from motionpatterns.plotting import (
    band_polygons,
    phase_color,
    plot_arclength_interpolation,
    plot_beliefs,
    plot_feature_points,
    plot_feature_selection,
    plot_generalized,
    plot_generalized_time,
    plot_sensors_with_phases,
    plot_trajectories_3d,
    save_figure,
)
from motionpatterns.plotting.style import PHASE_COLORS, class_colors

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
N_TRIALS = 3


@pytest.fixture(scope="module")
def trials(embedded_dir: Path) -> list[xr.Dataset]:
    """Three pick-and-place trials of one subject from the embedded data."""
    files = sorted(embedded_dir.glob("pick_and_place-s1-t0*.nc"))[:N_TRIALS]
    assert len(files) == N_TRIALS
    return [load_any(f)[0] for f in files]


@pytest.fixture(scope="module")
def segmentations(trials: list[xr.Dataset]) -> list[xr.Dataset]:
    return [segment(t) for t in trials]


@pytest.fixture(scope="module")
def features(trials, segmentations) -> list[xr.Dataset]:
    return [
        trial_features(t, phase_labels=s["phase_code"])
        for t, s in zip(trials, segmentations, strict=True)
    ]


@pytest.fixture(scope="module")
def table(features):
    return relevance_table(features)


@pytest.fixture
def planar_trials() -> list[xr.Dataset]:
    t = np.linspace(0.0, 2.0, 120)
    return [
        position_trial(
            t, np.column_stack([np.cos(t) + 0.1 * k, np.sin(t)]), units="cm", trial_id=str(k)
        )
        for k in range(2)
    ]


def _curve(n: int = 40, axes=dims.AXES_3D) -> xr.DataArray:
    s = np.linspace(0.0, 1.0, n)
    data = np.column_stack([np.cos(3 * s), np.sin(3 * s), s][: len(axes)])
    return xr.DataArray(
        data, dims=(dims.NTIME, dims.AXIS), coords={dims.NTIME: s, dims.AXIS: list(axes)}
    ).assign_attrs(units="in")


def _labelled(ax) -> bool:
    return bool(ax.get_xlabel()) and bool(ax.get_ylabel())


def _legend_texts(fig: Figure) -> list[str]:
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    return [t.get_text() for leg in legends for t in leg.get_texts()]


# -- style ----------------------------------------------------------------------------


def test_phase_colours_are_keyed_by_name():
    assert phase_color("reach") == PHASE_COLORS["reach"]
    assert phase_color("phase_1") != phase_color("phase_2")
    assert phase_color("custom_phase") == phase_color("custom_phase")


def test_direction_colours_are_distinct():
    vocab = direction_vocabulary(3, "cylindrical")
    colours = class_colors(vocab)
    assert len({colours[v] for v in vocab}) == len(vocab)


# -- Fig. 5 ---------------------------------------------------------------------------


def test_trajectories_3d(trials):
    fig = plot_trajectories_3d(trials)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 1
    ax = fig.axes[0]
    assert ax.name == "3d"
    assert _labelled(ax) and ax.get_zlabel() == "z (in)"
    assert ax.get_xlabel() == "x (in)"
    texts = _legend_texts(fig)
    assert {"start", "end", "object start"} <= set(texts)
    assert sum(t.startswith("pick_and_place") for t in texts) == N_TRIALS
    assert ax.get_title()


def test_trajectories_planar_is_2d(planar_trials):
    fig = plot_trajectories_3d(planar_trials, title="planar")
    ax = fig.axes[0]
    assert ax.name == "rectilinear"
    assert ax.get_xlabel() == "x (cm)" and ax.get_ylabel() == "y (cm)"
    assert ax.get_title() == "planar"


def test_trajectories_need_trials():
    with pytest.raises(InputError):
        plot_trajectories_3d([])


# -- Fig. 6 ---------------------------------------------------------------------------


def test_sensors_with_phases(trials, segmentations):
    ds, seg = trials[0], segmentations[0]
    fig = plot_sensors_with_phases(ds, seg, joints=["index_mcp"])
    assert len(fig.axes) == 4
    for ax in fig.axes:
        assert ax.get_ylabel()
    units = [ax.get_ylabel() for ax in fig.axes]
    assert any("(in/s)" in u for u in units)
    assert any("(N)" in u for u in units)
    assert any("(deg)" in u for u in units)
    assert fig.axes[-1].get_xlabel() == "time (s)"
    texts = _legend_texts(fig)
    assert set(map(str, seg[dims.PHASE].values)) <= set(texts)
    assert "true boundary" in texts
    # one shaded span per non-empty phase on every panel
    n_phases = int((seg["phase_end"] > seg["phase_start"]).sum())
    assert len(fig.axes[0].patches) == n_phases


def test_sensors_without_truth(trials, segmentations):
    fig = plot_sensors_with_phases(trials[0], segmentations[0], truth=False)
    assert "true boundary" not in _legend_texts(fig)


def test_sensors_segment_by_default_and_position_only(planar_trials):
    fig = plot_sensors_with_phases(planar_trials[0])
    assert len(fig.axes) == 2
    assert fig.axes[0].get_ylabel() == "speed (cm/s)"
    assert "phase_1" in _legend_texts(fig)


# -- Figs. 7 and 8 --------------------------------------------------------------------


def test_feature_points_all(features):
    fig = plot_feature_points(features)
    assert len(fig.axes) == 1
    ax = fig.axes[0]
    assert _labelled(ax) and ax.get_zlabel()
    n = sum(f.sizes[dims.STEP] for f in features)
    assert sum(len(c.get_offsets()) for c in ax.collections) == n
    assert "trial path" in _legend_texts(fig)


@pytest.mark.parametrize("source", ["table", "points"])
def test_feature_points_relevant(features, table, source):
    rel = table if source == "table" else relevant_points(features, table)
    fig = plot_feature_points(features, rel)
    ax = fig.axes[0]
    expected = relevant_points(features, table)
    expected = expected[expected["kind"] == "direction"]
    assert sum(len(c.get_offsets()) for c in ax.collections) == len(expected)
    assert ax.get_title().startswith("Relevant")
    assert set(expected["feature"]) <= set(_legend_texts(fig))


def test_feature_points_orientation(features, table):
    fig = plot_feature_points(features, table, kind="orientation", title="orientation")
    assert fig.axes[0].get_title() == "orientation"


def test_feature_selection_two_panels(features, table):
    fig = plot_feature_selection(features, table)
    assert len(fig.axes) == 2
    assert all(_labelled(ax) for ax in fig.axes)
    assert fig.axes[0].get_xlim() == fig.axes[1].get_xlim()
    assert len(fig.legends) == 1


# -- Fig. 9 ---------------------------------------------------------------------------


def test_generalized_views(trials, features, table):
    mean = _curve()
    low, high = mean - 0.2, mean + 0.2
    low.attrs["credible_mass"] = 0.9
    pts = relevant_points(features, table)
    fig = plot_generalized(trials, mean, low, high, feature_points=pts)
    assert len(fig.axes) == 2
    assert [ax.get_ylabel() for ax in fig.axes] == ["y (in)", "z (in)"]
    assert all(ax.get_xlabel() == "x (in)" for ax in fig.axes)
    texts = _legend_texts(fig)
    assert "generalized trajectory" in texts
    assert "90% credible band" in texts
    assert f"demonstrations ({N_TRIALS})" in texts


def test_generalized_without_band_or_trials():
    fig = plot_generalized(None, _curve(), views=(("x", "y"),))
    assert len(fig.axes) == 1
    assert "credible band" not in _legend_texts(fig)


def test_generalized_drops_views_missing_axes():
    fig = plot_generalized(None, _curve(axes=("x", "y")))
    assert len(fig.axes) == 1
    with pytest.raises(InputError):
        plot_generalized(None, _curve(axes=("x", "y")), views=(("x", "z"),))


def test_generalized_band_shape_checked():
    mean = _curve()
    with pytest.raises(InputError):
        plot_generalized(None, mean, mean.isel({dims.NTIME: slice(1, None)}), mean)
    with pytest.raises(InputError):
        plot_generalized(None, mean, mean - 1, None)


def test_generalized_time(trials):
    mean = _curve()
    fig = plot_generalized_time(mean, mean - 0.1, mean + 0.1, trials=trials)
    assert len(fig.axes) == 3
    assert [ax.get_ylabel() for ax in fig.axes] == ["x (in)", "y (in)", "z (in)"]
    assert fig.axes[-1].get_xlabel() == "normalised time"
    assert "credible band" in _legend_texts(fig)


def test_band_polygons_cover_boxes():
    low = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]])
    polys = band_polygons(low, low + 0.5)
    assert len(polys) == 2
    assert all(p.shape[1] == 2 and len(p) >= 4 for p in polys)
    assert band_polygons(low[:1], low[:1] + 1)[0].shape == (4, 2)


# -- Fig. 10 --------------------------------------------------------------------------


def test_arclength_interpolation():
    curve = _curve(100).rename({dims.NTIME: "s"})
    points = curve.isel(s=slice(None, None, 10)).values
    fig = plot_arclength_interpolation(points, curve)
    assert len(fig.axes) == 2  # the 3-D axes and the colour bar
    ax = fig.axes[0]
    assert _labelled(ax) and ax.get_zlabel() == "z (in)"
    assert "arc length (in)" in fig.axes[1].get_ylabel()
    assert {"interpolating curve", "feature points"} <= set(_legend_texts(fig))


def test_arclength_planar_from_frame(features, table):
    pts = relevant_points(features, table)
    curve = xr.DataArray(
        pts[["x", "y"]].to_numpy()[:50], dims=("s", dims.AXIS), coords={dims.AXIS: ["x", "y"]}
    )
    fig = plot_arclength_interpolation(pts[["x", "y"]].iloc[:50], curve, units="in")
    assert fig.axes[0].name == "rectilinear"
    assert fig.axes[0].get_xlabel() == "x (in)"


# -- Table I --------------------------------------------------------------------------


def _beliefs() -> xr.DataArray:
    b = np.array([[45.0, 55.0], [48.1, 51.9], [59.32, 40.68], [69.83, 30.17], [78.0, 22.0]])
    return xr.DataArray(
        b / 100.0,
        dims=(dims.PHASE, dims.TASK),
        coords={
            dims.PHASE: ["reach", "load", "lift", "transport", "release"],
            dims.TASK: ["pick_and_place", "pick_and_lift"],
        },
    )


def test_beliefs():
    b = _beliefs()
    fig = plot_beliefs(
        b,
        true_task="pick_and_place",
        beliefs_low=(b - 0.05).clip(0, 1),
        beliefs_high=(b + 0.05).clip(0, 1),
    )
    assert len(fig.axes) == 1
    ax = fig.axes[0]
    assert _labelled(ax)
    assert ax.get_ylim() == (0.0, 1.0)
    assert [t.get_text() for t in ax.get_xticklabels()] == [
        "reach",
        "load",
        "lift",
        "transport",
        "release",
    ]
    texts = _legend_texts(fig)
    assert "pick and place (true task)" in texts and "pick and lift" in texts


def test_beliefs_transposed_and_checked():
    b = _beliefs().T
    fig = plot_beliefs(b)
    assert len(fig.axes) == 1
    with pytest.raises(InputError):
        plot_beliefs(b, true_task="push_and_slide")
    with pytest.raises(InputError):
        plot_beliefs(b.rename({dims.TASK: "goal"}))


# -- save_figure ----------------------------------------------------------------------


def test_save_figure_writes_png(tmp_path):
    fig = plot_beliefs(_beliefs())
    out = save_figure(fig, tmp_path / "sub" / "beliefs.png", dpi=60)
    assert out == tmp_path / "sub" / "beliefs.png"
    data = out.read_bytes()
    assert data[:8] == PNG_SIGNATURE and len(data) > 1000
    assert sorted(p.name for p in out.parent.iterdir()) == ["beliefs.png"]


def test_save_figure_replaces_and_cleans_up_on_error(tmp_path, monkeypatch):
    target = tmp_path / "fig.png"
    target.write_bytes(b"old")
    fig = plot_beliefs(_beliefs())

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(fig, "savefig", boom)
    with pytest.raises(RuntimeError):
        save_figure(fig, target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]
    save_figure(plot_beliefs(_beliefs()), target, dpi=50)
    assert target.read_bytes()[:8] == PNG_SIGNATURE
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]
