"""Study figures: every format written, integer update ticks, bands clipped, units."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

from aicsm_jax import plots

TAUS = np.array([120.0, 150.0, 180.0, 210.0, 240.0])


def _results(learner: str, n_seeds: int = 3, n_updates: int = 7, seed: int = 0):
    rng = np.random.default_rng(seed)
    # Success rates near 1 with a wide spread: an unclipped +-1 std band leaves [0, 1].
    success = np.clip(0.9 + 0.3 * rng.standard_normal((n_seeds, n_updates)), 0, 1)
    return {
        "sp_exp": np.clip(0.95 + 0.2 * rng.standard_normal((n_seeds, n_updates)), 0, 1),
        "sp_lin": -5 + rng.standard_normal((n_seeds, n_updates)),
        "success_rate": success,
        "task": rng.choice(TAUS, (n_seeds, n_updates)),
        "tau_values": TAUS,
        "meta": {
            "spec": {
                "task": "basketball",
                "n_seeds": n_seeds,
                "learner": {"learner": learner},
            }
        },
    }


@pytest.fixture
def results():
    return [_results("active"), _results("random", seed=1)]


def test_plot_studies_writes_every_format(results, tmp_path):
    paths = plots.plot_studies(results, tmp_path, formats=("png", "pdf", "svg"))
    names = {"skill_performance", "success_rate", "tasks_practised"}
    assert {p.stem for p in paths} == names
    assert sorted(p.suffix for p in paths) == sorted([".png", ".pdf", ".svg"] * 3)
    magic = {".png": b"\x89PNG", ".pdf": b"%PDF", ".svg": b"<?xml"}
    for p in paths:
        assert p.read_bytes().startswith(magic[p.suffix]), p
    assert b"<svg" in (tmp_path / "success_rate.svg").read_bytes()


def test_plot_studies_default_is_png_and_refuses_unknown_formats(results, tmp_path):
    paths = plots.plot_studies(results, tmp_path)
    assert [p.suffix for p in paths] == [".png"] * 3
    with pytest.raises(ValueError, match="formats"):
        plots.plot_studies(results, tmp_path, formats=("png", "jpeg"))
    with pytest.raises(ValueError, match="band"):
        plots.plot_studies(results, tmp_path, band="iqr")


def _band_limits(ax):
    (band,) = ax.collections
    y = np.concatenate([p.vertices[:, 1] for p in band.get_paths()])
    return y.min(), y.max()


@pytest.mark.parametrize("band", ["std", "ci95"])
def test_bands_stay_in_the_range_of_the_quantity(results, band):
    one = results[:1]
    fig = plots.success_rate_figure(one, band=band)
    lo, hi = _band_limits(fig.axes[0])
    assert lo >= 0.0 and hi <= 100.0
    plt.close(fig)
    fig = plots.skill_performance_figure(one, "sp_exp", band=band)
    lo, hi = _band_limits(fig.axes[0])
    assert lo >= 0.0 and hi <= 1.0
    plt.close(fig)
    # The unclipped band does leave [0, 1]: the clip above did something.
    y = one[0]["success_rate"]
    assert (y.mean(0) + y.std(0)).max() > 1.0


def test_ci95_band_is_narrower_than_std():
    y = np.random.default_rng(0).normal(size=(50, 4))
    widths = {}
    for band in ("std", "ci95"):
        fig, ax = plt.subplots()
        plots.mean_band(ax, y, "x", "k", band=band)
        lo, hi = _band_limits(ax)
        widths[band] = hi - lo
        plt.close(fig)
    assert widths["ci95"] < 0.5 * widths["std"]


def test_update_axes_have_integer_ticks_and_tau_has_units(results):
    figs = [
        plots.skill_performance_figure(results),
        plots.success_rate_figure(results),
        plots.tasks_practised_figure(results),
    ]
    for fig in figs:
        fig.canvas.draw()
        for ax in fig.axes:
            if ax.get_xlabel() != "policy updates":
                continue
            ticks = ax.get_xticks()
            assert len(ticks) >= 2
            np.testing.assert_array_equal(ticks, np.round(ticks))
    practised = figs[2]
    assert practised.axes[0].get_ylabel() == r"basket distance $\tau$ (cm)"
    for fig in figs:
        texts = [t.get_text() for ax in fig.axes for t in (ax.title, ax.yaxis.label)]
        assert not any("+-" in t or "tau_eval" in t for t in texts), texts
        plt.close(fig)


def test_tasks_practised_has_a_colour_bar_on_one_scale(results):
    fig = plots.tasks_practised_figure(results)
    panels = [ax for ax in fig.axes if ax.images]
    assert len(panels) == 2
    (cbar_ax,) = [ax for ax in fig.axes if ax not in panels]
    assert cbar_ax.get_ylabel() == "seeds practising it"
    limits = {im.get_clim() for ax in panels for im in ax.images}
    assert len(limits) == 1  # both panels share one colour scale
    counts = panels[0].images[0].get_array()
    assert counts.shape == (len(TAUS), 7)
    # Every seed practises exactly one task parameter per update.
    np.testing.assert_array_equal(np.asarray(counts).sum(axis=0), 3)
    plt.close(fig)


def test_tasks_practised_with_a_two_dimensional_tau(tmp_path):
    """A (K, 2) grid: one row per grid point, counts of (S, U, 2) task records."""
    grid = np.array([[120.0, 135.0], [120.0, 155.0], [240.0, 135.0]])
    r = _results("active", n_seeds=2, n_updates=3)
    r["tau_values"] = grid
    r["task"] = grid[np.array([[0, 0, 2], [0, 1, 2]])]  # (2, 3, 2)
    counts = plots._practised(r)
    np.testing.assert_array_equal(counts, [[2, 1, 0], [0, 1, 0], [0, 0, 2]])
    fig = plots.tasks_practised_figure([r])
    assert fig.axes[0].get_ylabel() == "task parameter (grid index)"
    plt.close(fig)


def test_a_user_task_is_labelled_with_its_own_units():
    r = _results("active")
    r["meta"]["spec"]["task"] = "examples.reach_task:make_task"
    fig = plots.tasks_practised_figure([r], units="rad")
    assert fig.axes[0].get_ylabel() == r"task parameter $\tau$ (rad)"
    plt.close(fig)
    fig = plots.tasks_practised_figure([r])  # no units known: none invented
    assert fig.axes[0].get_ylabel() == r"task parameter $\tau$"
    plt.close(fig)
    assert plots.tau_label("ball_in_cup") == r"string length $\tau$ (cm)"


def _by_label(ax) -> dict:
    handles, labels = ax.get_legend_handles_labels()
    return dict(zip(labels, handles, strict=True))


def test_5_4_figure_bands_stay_in_range_and_its_dashed_line_is_labelled():
    from aicsm_jax.experiments import active_vs_random as avr

    results = {"active": _results("active"), "random": _results("random", seed=1)}
    big = {"at_update": 4, "at_update_is_active_median": True}
    fig = avr.comparison_figure("Fig. 23", "basketball", results, big)
    sp_ax, sr_ax = fig.axes
    for ax, top in ((sp_ax, 1.0), (sr_ax, 100.0)):
        assert len(ax.collections) == 2  # one band per study
        for band in ax.collections:
            y = np.concatenate([p.vertices[:, 1] for p in band.get_paths()])
            assert y.min() >= 0.0 and y.max() <= top
        dashed = _by_label(ax)["active: median updates to success (4)"]
        assert dashed.get_linestyle() == "--"
        assert ax.get_legend() is not None
    assert sr_ax.get_ylim() == (-5.0, 105.0)
    y = results["active"]["success_rate"]
    assert (y.mean(0) + y.std(0)).max() > 1.0  # the clip had something to do
    plt.close(fig)


def test_outcomes_figure_axes_say_their_units():
    from aicsm_jax.experiments import active_vs_random as avr

    fin = [0.1, 0.5, 0.9]
    share = {g: [0.2] * len(TAUS) for g in ("high", "stuck", "all")}
    outcomes = {
        k: {
            "final_success_per_seed": fin,
            "stuck_pct": 33.0,
            "high_pct": 33.0,
            "practised_share": share,
            "tau_values": TAUS.tolist(),
        }
        for k in avr.LEARNERS
    }
    fig = avr.outcome_figure(outcomes, "basketball", 3, "cm")
    hist_ax, share_ax = fig.axes
    assert "fraction of the grid" in hist_ax.get_xlabel()
    assert share_ax.get_xlabel().startswith("task parameter practised (cm)")
    assert share_ax.get_ylabel() == "share of policy updates (%)"
    assert set(_by_label(share_ax)) == {
        "active, ended >= 80%",
        "active, ended < 20%",
        "random, all seeds",
    }
    plt.close(fig)


def test_importing_the_figure_modules_leaves_the_backend_alone(tmp_path):
    """A notebook's or GUI's backend stays as it was: the package draws on
    Figure objects (no pyplot), and a figure still saves as PNG."""
    import subprocess
    import sys

    code = (
        "import matplotlib; matplotlib.use('pdf')\n"
        "import aicsm_jax.plots, aicsm_jax.render, aicsm_jax.experiments.common\n"
        "assert matplotlib.get_backend() == 'pdf', matplotlib.get_backend()\n"
        "import sys; assert 'matplotlib.pyplot' not in sys.modules\n"
        "fig, ax = aicsm_jax.plots.subplots(1, 2, figsize=(3, 2))\n"
        "ax[0].plot([0, 1]); fig.savefig(sys.argv[1])\n"
    )
    out = tmp_path / "f.png"
    p = subprocess.run(
        [sys.executable, "-c", code, str(out)], capture_output=True, text=True
    )
    assert p.returncode == 0, p.stderr[-2000:]
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
