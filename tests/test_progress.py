"""aicsm_jax.progress: the study's lines, its bar and the per-update metrics."""

from types import SimpleNamespace

import numpy as np
import pytest

from aicsm_jax.progress import StudyProgress, update_metrics


def _hist():
    # 2 seeds, 3 updates
    return SimpleNamespace(
        sp_exp=np.array([[0.1, 0.2, 0.3], [0.3, 0.4, 0.5]]),
        sp_lin=np.array([[1.0, 2.0, 3.0], [3.0, 4.0, 5.0]]),
        success_rate=np.array([[0.0, 0.5, 1.0], [0.0, 1.0, 1.0]]),
        rollouts=np.array([[4, 8, 12], [4, 8, 16]]),
    )


def test_update_metrics_are_the_means_over_seeds_of_one_update():
    m = update_metrics(_hist(), 1)
    assert m == pytest.approx(
        {
            "sp_exp": 0.3,
            "sp_exp_std": 0.1,
            "sp_lin": 3.0,
            "success_rate": 0.75,
            "success_rate_std": 0.25,
            "rollouts": 8.0,
        }
    )
    assert all(type(v) is float for v in m.values())
    assert update_metrics(_hist(), 2)["rollouts"] == 14.0


def test_a_function_gets_one_line_per_chunk_and_the_notices():
    lines = []
    p = StudyProgress(lines.append, total=3, label="toy/active")
    p.start(0)  # no "compiling" notice outside the bar
    p.note("resuming at 1")
    p.chunk(2, 2, update_metrics(_hist(), 1), 1.25)
    p.close()
    assert lines == [
        "resuming at 1",
        "[toy/active] updates 2/3: SP 0.300 +- 0.100, success 75% (1.2 s)",
    ]


def test_none_is_silent(capsys):
    p = StudyProgress(None, total=3, label="x")
    p.start(0)
    p.note("nothing")
    p.chunk(3, 3, update_metrics(_hist(), 2), 1.0)
    p.close()
    assert capsys.readouterr() == ("", "")


def test_the_bar_is_on_stderr_after_the_compiling_notice(capsys):
    p = StudyProgress("bar", total=3, label="toy/active")
    p.start(0)
    p.chunk(3, 3, update_metrics(_hist(), 2), 1.0)
    p.close()
    out, err = capsys.readouterr()
    assert out == ""
    assert err.index("compiling the study's programs") < err.index("toy/active:")
    assert "3/3" in err


def test_a_finished_study_has_no_compiling_notice(capsys):
    p = StudyProgress("bar", total=3, label="t")
    p.start(3)
    p.close()
    assert "compiling" not in capsys.readouterr().err


@pytest.mark.parametrize("bad", ["lines", 1, True])
def test_other_progress_values_are_refused(bad):
    with pytest.raises(ValueError, match="progress must be"):
        StudyProgress(bad, total=1, label="x")
