"""Scene composition: quiet (no MjSpec warnings, no MUJOCO_LOG.TXT), names kept."""

import subprocess
import sys
import warnings

import mujoco
import pytest

from aicsm_jax.tasks import scene

SCENES = [
    ("ball_in_cup_world.xml", "ball_in_cup_tool.xml", "cup"),
    ("basketball_world.xml", "basketball_tool.xml", "ball_holder"),
]


def test_compose_prints_nothing_and_writes_no_log(tmp_path):
    # A fresh process: MuJoCo's default handler prints each warning and appends
    # it to MUJOCO_LOG.TXT in the current folder.
    code = (
        "import warnings; warnings.simplefilter('error')\n"
        "from aicsm_jax.tasks import scene\n"
        f"for files in {SCENES!r}:\n"
        "    scene.compose(*files).compile()\n"
        "    scene.load_model(*files)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        check=False,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    assert proc.stderr == ""
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("files", SCENES)
def test_compose_keeps_the_names_of_the_mjcf_files(files):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = scene.compose(*files).compile()
    for joint in scene.ARM_JOINTS:
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint) >= 0
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, files[2]) >= 0


def test_other_mujoco_warnings_reach_python_and_the_handler_is_restored():
    before = mujoco.get_mju_user_warning()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with scene._quiet_empty_prefix():
            handler = mujoco.get_mju_user_warning()  # what mju_warning calls
            handler(scene._EMPTY_PREFIX + " may prevent the model from ...")
            handler("something else")
    assert [str(w.message) for w in caught] == ["MuJoCo: something else"]
    assert caught[0].category is RuntimeWarning
    assert mujoco.get_mju_user_warning() is before


def test_mjx_only_physics_keys_are_checked_and_leave_mujoco_c_alone():
    """impl / graph_mode / capacities are MJX's own: validated, never applied to
    the MjModel, and impl='jax' (the default) drops out of the settings so that a
    study's fingerprint does not change when it is named."""
    assert scene.check_physics({"impl": "jax"}) == {}
    warp = scene.check_physics(
        {"impl": "warp", "graph_mode": "warp_staged", "nconmax": 8, "njmax": 32}
    )
    assert warp["impl"] == "warp" and warp["nconmax"] == 8
    assert scene.check_physics("warp") == {"impl": "warp"}
    bad = [
        ({"impl": "cuda"}, "impl must be one of"),
        ({"graph_mode": "warp"}, "MJX-Warp only"),
        ({"impl": "warp", "graph_mode": "cuda"}, "graph_mode must be one of"),
        ({"impl": "warp", "nconmax": 0}, "nconmax must be an integer >= 1"),
        ({"impl": "warp", "njmax": 2.5}, "njmax must be an integer >= 1"),
        ({"impl": "warp", "nconmax": True}, "nconmax must be an integer >= 1"),
    ]
    for physics, msg in bad:
        with pytest.raises(ValueError, match=msg):
            scene.check_physics(physics)
    m = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    before = (m.opt.iterations, m.opt.ls_iterations, m.opt.jacobian)
    scene.apply_physics(m, warp)
    assert (m.opt.iterations, m.opt.ls_iterations, m.opt.jacobian) == before
