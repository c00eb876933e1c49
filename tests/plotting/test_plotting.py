"""Figures of motionpatterns.plotting: axes, labels, legends and PNG output."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
import xarray as xr
from matplotlib.collections import LineCollection, PathCollection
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
    plot_relevance_forest,
    plot_sensors_with_phases,
    plot_trajectories_3d,
    save_figure,
)
from motionpatterns.plotting.style import (
    FONT_SIZES,
    PHASE_COLORS,
    class_colors,
    class_styles,
    pretty,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
N_TRIALS = 3
#: most entries a figure's legends may have together
MAX_LEGEND_ENTRIES = 14


@pytest.fixture(scope="module")
def trials(embedded_dir: Path) -> list[xr.Dataset]:
    """Three pick-and-place trials of one subject from the embedded data."""
    files = sorted(embedded_dir.glob("pick_and_place-s1-t0*.nc"))[:N_TRIALS]
    assert len(files) == N_TRIALS
    return [load_any(f)[0] for f in files]


@pytest.fixture(scope="module")
def subject_trials(embedded_dir: Path) -> list[xr.Dataset]:
    """Two pick-and-place trials of each of three subjects."""
    files = [embedded_dir / f"pick_and_place-s{s}-t0{t}.nc" for s in (1, 2, 3) for t in (1, 2)]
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
    assert len(fig.axes) == 2  # one subject: coloured by trial order, with a colour bar
    ax, cbar = fig.axes
    assert ax.name == "3d"
    assert _labelled(ax) and ax.get_zlabel() == "z (in)"
    assert ax.get_xlabel() == "x (in)"
    assert cbar.get_ylabel().startswith("trial number")
    texts = _legend_texts(fig)
    assert texts == [f"trials ({N_TRIALS})", "start", "end", "object start"]
    assert "pick and place" in ax.get_title()


def test_trajectories_legend_by_subject(subject_trials):
    fig = plot_trajectories_3d(subject_trials)
    assert len(fig.axes) == 1  # no colour bar
    texts = _legend_texts(fig)
    assert texts[:3] == ["subject s1 (2)", "subject s2 (2)", "subject s3 (2)"]
    assert len(texts) <= MAX_LEGEND_ENTRIES
    assert not any(t.startswith("pick_and_place-") for t in texts)
    lines = fig.axes[0].get_lines()
    assert len({line.get_color() for line in lines}) == 3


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
    styles = class_styles(expected["feature"].unique())
    assert {pretty(styles[f].group) for f in expected["feature"]} <= set(_legend_texts(fig))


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


# -- figures for a paper: legends, labels, titles, one font scale ---------------------

TASK = "pick_and_place"


def _occurrence_draws() -> xr.DataArray:
    rng = np.random.default_rng(0)
    feats = ["still", "up", "down", "further"]
    shape = (2, 50, 1, 2, len(feats))
    centre = np.array([0.1, 0.95, 0.5, 0.3])
    data = np.clip(centre + 0.05 * rng.standard_normal(shape), 0.0, 1.0)
    return xr.DataArray(
        data,
        dims=("chain", "draw", dims.TASK, dims.PHASE, dims.DIRECTION),
        coords={dims.TASK: [TASK], dims.PHASE: ["lift", "hold"], dims.DIRECTION: feats},
        name="p_occurrence",
    )


@pytest.fixture(scope="module")
def paper_figures(trials, segmentations, features, table) -> dict[str, Figure]:
    """One figure of every figure function, on the embedded pick-and-place trials."""
    mean = _curve()
    pts = relevant_points(features, table)
    curve = _curve(200).rename({dims.NTIME: "s"})
    b = _beliefs()
    return {
        "trajectories": plot_trajectories_3d(trials),
        "sensors": plot_sensors_with_phases(trials[0], segmentations[0]),
        "feature_points": plot_feature_points(features),
        "feature_selection": plot_feature_selection(features, table),
        "generalized": plot_generalized(trials, mean, mean - 0.1, mean + 0.1, task=TASK),
        "generalized_time": plot_generalized_time(mean, mean - 0.1, mean + 0.1, task=TASK),
        "arclength": plot_arclength_interpolation(pts, curve, task=TASK),
        "relevance": plot_relevance_forest(_occurrence_draws()),
        "beliefs": plot_beliefs(b, true_task=TASK, beliefs_low=b - 0.02, beliefs_high=b + 0.02),
    }


def _titles(fig: Figure) -> list[str]:
    sup = fig.get_suptitle()
    return [t for t in [sup, *(ax.get_title() for ax in fig.axes)] if t]


def _plot_axes(fig: Figure) -> list:
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


def test_legends_are_summaries(paper_figures):
    for name, fig in paper_figures.items():
        n = len(_legend_texts(fig))
        assert 1 <= n <= MAX_LEGEND_ENTRIES, (name, n)


def test_every_axis_is_labelled(paper_figures):
    for name, fig in paper_figures.items():
        for ax in fig.axes:
            if ax.get_label() == "<colorbar>":
                assert ax.get_ylabel(), name
                continue
            assert ax.get_ylabel(), name
            shares_x = ax.get_shared_x_axes().get_siblings(ax)
            assert ax.get_xlabel() or any(o.get_xlabel() for o in shares_x), name
            if ax.name == "3d":
                assert ax.get_zlabel(), name


def test_length_axes_carry_units(paper_figures):
    for name in ("trajectories", "feature_points", "generalized", "arclength"):
        ax = paper_figures[name].axes[0]
        assert ax.get_xlabel().endswith("(in)") and ax.get_ylabel().endswith("(in)"), name


def test_titles_name_the_task(paper_figures):
    for name, fig in paper_figures.items():
        text = " ".join(_titles(fig))
        assert TASK in text or pretty(TASK) in text, (name, text)


def _sizes(texts) -> set[float]:
    return {round(t.get_fontsize(), 2) for t in texts if t.get_text()}


def test_one_font_scale_across_figures(paper_figures):
    titles, labels, ticks, legends = set(), set(), set(), set()
    for fig in paper_figures.values():
        if fig.get_suptitle():
            titles |= _sizes([fig._suptitle])
        for ax in fig.axes:
            titles |= _sizes([ax.title])
            labels |= _sizes([ax.xaxis.label, ax.yaxis.label])
            if ax.name == "3d":
                labels |= _sizes([ax.zaxis.label])
            ticks |= _sizes(ax.get_xticklabels() + ax.get_yticklabels())
        for leg in [*fig.legends, *(ax.get_legend() for ax in fig.axes if ax.get_legend())]:
            legends |= _sizes(leg.get_texts())
    assert titles == {FONT_SIZES["title"]}
    assert labels == {FONT_SIZES["label"]}
    assert ticks == {FONT_SIZES["tick"]}
    assert legends == {FONT_SIZES["legend"]}


def test_style_does_not_leak(trials):
    before = dict(matplotlib.rcParams)
    plot_trajectories_3d(trials)
    assert dict(matplotlib.rcParams) == before


def test_arclength_curve_above_fewer_markers(features, table):
    pts = relevant_points(features, table)
    curve = _curve(200).rename({dims.NTIME: "s"})
    fig = plot_arclength_interpolation(pts, curve, task=TASK, max_points=100)
    ax = fig.axes[0]
    assert ax.computed_zorder is False  # 3-D axes would otherwise reorder by depth
    (scatter,) = [c for c in ax.collections if isinstance(c, PathCollection)]
    (curve_lines,) = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(scatter.get_offsets()) <= 100 < len(pts)
    assert curve_lines.get_zorder() > scatter.get_zorder()
    assert scatter.get_alpha() < 1
    assert "feature points (100 of" in " ".join(_legend_texts(fig))


def test_direction_classes_grouped_by_hue_and_marker():
    vocab = direction_vocabulary(3, "cylindrical")
    styles = class_styles(vocab)
    assert len(vocab) > 20
    pairs = {(styles[v].color, styles[v].marker) for v in vocab}
    assert len(pairs) == len(vocab)  # every class distinguishable
    groups = {styles[v].group for v in vocab}
    assert len(groups) <= 10 and {styles[v].shape for v in vocab} <= {None, "level", "up", "down"}
    assert len({styles[v].color for v in vocab if styles[v].group != "still"}) == len(groups) - 1


def test_many_other_classes_are_grouped():
    vocab = [f"c{k}" for k in range(15)]
    counts = {f"c{k}": 100 - k for k in range(15)}
    styles = class_styles(vocab, counts)
    kept = [v for v in vocab if not styles[v].group.startswith("other")]
    assert kept == [f"c{k}" for k in range(8)]
    assert len({styles[v].color for v in kept}) == len(kept)
    assert {styles[v].group for v in vocab[8:]} == {"other (7 classes)"}


def test_feature_points_legend_is_short(features):
    fig = plot_feature_points(features)
    texts = _legend_texts(fig)
    assert len(texts) <= MAX_LEGEND_ENTRIES
    assert "trial path" in texts


def test_relevance_forest(paper_figures):
    fig = paper_figures["relevance"]
    ax = fig.axes[0]
    assert len(ax.get_yticklabels()) == 8
    assert ax.get_yticklabels()[0].get_text() == "lift: still"
    assert ax.get_xlabel().startswith("P(")
    assert ax.get_xlim() == (-0.02, 1.02)
    texts = _legend_texts(fig)
    assert {"relevant", "not relevant", "threshold 0.7"} <= set(texts)


def test_relevance_forest_selection_and_checks():
    p = _occurrence_draws()
    fig = plot_relevance_forest(p, phase="hold", min_mean=0.2, title="t")
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert labels == ["hold: up", "hold: down", "hold: further"]
    assert fig.axes[0].get_title() == "t"
    fig = plot_relevance_forest(p, min_mean=0.4)  # rows, not features, are left out
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert labels == ["lift: up", "lift: down", "hold: up", "hold: down"]
    with pytest.raises(InputError):
        plot_relevance_forest(p.isel(chain=0))
    with pytest.raises(InputError, match="min_mean"):
        plot_relevance_forest(p, min_mean=0.99)
