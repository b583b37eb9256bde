"""Composes task scenes from the shared LWR4+ arm, a tool and a world, by MjSpec.

Each task keeps two MJCF files in ``scenes/``: ``<task>_tool.xml`` (the body
mounted on the flange, e.g. the cup) and ``<task>_world.xml`` (options, floor,
free objects, tendons, the hoop...). The arm is ``scenes/lwr4.xml``, never
copied. The world may hold a ``<frame name="arm_mount">`` where the arm's base
goes; without one it stands at the origin. References from the world to the
tool (a tendon site on the cup) are resolved when the composed spec compiles.

The parts are attached with an empty prefix, so the composed model keeps the
names of the MJCF files (joints "A1".."A7", the world's references to tool
sites). MjSpec warns about every such attach ("may prevent the model from being
saved correctly") through ``mju_warning``, which prints and appends to
``MUJOCO_LOG.TXT`` in the current folder, and again as a Python ``UserWarning``
when the spec compiles. The composed spec is compiled, never saved, and the
compiler refuses a repeated name ("repeated name 'cup' in body"), so
``compose`` drops exactly that message while it attaches (any other MuJoCo
warning is passed on as a Python warning) and returns a copy of the spec,
which carries no pending warning.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.resources
import warnings
from collections.abc import Iterator
from pathlib import Path

import mujoco

ARM_JOINTS = ("A1", "A2", "A3", "A4", "A5", "A6", "A7")


def scene_path(name: str) -> Path:
    """Returns the path of an MJCF file shipped in ``scenes/``."""
    try:
        base = Path(str(importlib.resources.files("aicsm_jax.scenes")))
    except ModuleNotFoundError:  # pragma: no cover - running from a bare checkout
        base = Path(__file__).resolve().parents[2] / "scenes"
    path = base / name
    if not path.is_file():
        raise FileNotFoundError(f"scene file {name!r} not found in {base}")
    return path


def compose(world_file: str, tool_file: str, tool_body: str) -> mujoco.MjSpec:
    """Returns the spec of arm + tool (on the flange) + world.

    Args:
      world_file: file name in ``scenes/`` of the world MJCF.
      tool_file: file name in ``scenes/`` of the tool MJCF.
      tool_body: name of the tool's root body in ``tool_file``.
    """
    arm = mujoco.MjSpec.from_file(str(scene_path("lwr4.xml")))
    tool = mujoco.MjSpec.from_file(str(scene_path(tool_file)))
    world = mujoco.MjSpec.from_file(str(scene_path(world_file)))
    with _quiet_empty_prefix():
        # An empty prefix keeps the names of the MJCF files (joints "A1".."A7").
        arm.site("flange").attach_body(tool.body(tool_body), "", "")
        mount = world.frame("arm_mount") if _has_frame(world, "arm_mount") else None
        target = mount if mount is not None else world.worldbody.add_frame()
        target.attach_body(arm.body("lwr_base"), "", "")
    # The copy drops the attach warnings the spec would repeat when it compiles.
    return world.copy()


_EMPTY_PREFIX = "Attaching a spec with an empty prefix"


@contextlib.contextmanager
def _quiet_empty_prefix() -> Iterator[None]:
    """Drops MjSpec's empty-prefix warning; other MuJoCo warnings become warnings.

    MuJoCo's default warning handler prints and writes ``MUJOCO_LOG.TXT`` into
    the current folder; a user handler replaces both. The previous handler is
    restored on exit.
    """
    previous = mujoco.get_mju_user_warning()

    def handler(msg: str) -> None:
        if not msg.startswith(_EMPTY_PREFIX):
            warnings.warn(f"MuJoCo: {msg}", RuntimeWarning, stacklevel=2)

    mujoco.set_mju_user_warning(handler)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def _has_frame(spec: mujoco.MjSpec, name: str) -> bool:
    try:
        return spec.frame(name) is not None
    except Exception:  # noqa: BLE001 - older MjSpec raises instead of returning None
        return False


# Solver options a task may override (docs/scenes.md gives each one's measured
# effect). The rest are MJX's only and leave the MjModel (and MuJoCo C) as it is:
# ``scan_unroll``, the unroll of the physics substep scan; ``impl``, MJX's
# implementation ("jax": MJX-JAX, "warp": MuJoCo Warp behind MJX's API, NVIDIA
# GPUs only); ``graph_mode``, how MJX-Warp captures its kernels in CUDA graphs
# ("jax", "warp", "warp_staged"; MJX's default where unset); ``nconmax`` and
# ``njmax``, MJX-Warp's contact capacity per world and constraint capacity per
# world (``physics.WARP_CAPACITY`` where unset).
SOLVER_KEYS = ("iterations", "ls_iterations", "jacobian", "tolerance")
MJX_KEYS = ("scan_unroll", "impl", "graph_mode", "nconmax", "njmax")
PHYSICS_KEYS = SOLVER_KEYS + MJX_KEYS
IMPLS = ("jax", "warp")
GRAPH_MODES = ("jax", "warp", "warp_staged")
_JACOBIAN = {
    "dense": mujoco.mjtJacobian.mjJAC_DENSE,
    "sparse": mujoco.mjtJacobian.mjJAC_SPARSE,
    "auto": mujoco.mjtJacobian.mjJAC_AUTO,
}


# Named settings: "default" is the scene files' own; "fast" halves the line
# search and takes the dense Jacobian (MJX parity holds, tests/test_mjx_parity.py);
# "it1" is one Newton iteration as well, which breaks the catches (kept only to
# measure what the solver costs). docs/scenes.md gives each one's effect.
PHYSICS_PRESETS = {
    "default": {},
    "fast": {"iterations": 4, "ls_iterations": 4, "jacobian": "dense"},
    "it1": {"iterations": 1, "ls_iterations": 4, "jacobian": "dense"},
    # MuJoCo Warp through MJX with the scene's own solver settings.
    "warp": {"impl": "warp"},
}


def check_physics(physics: dict | str | None) -> dict:
    """Returns the physics overrides as a plain dict; ValueError for bad ones.

    Args:
      physics: a dict of ``PHYSICS_KEYS`` overrides, a ``PHYSICS_PRESETS`` name,
        or None (the scene's own settings).
    """
    if isinstance(physics, str):
        if physics not in PHYSICS_PRESETS:
            raise ValueError(
                f"physics preset must be one of {sorted(PHYSICS_PRESETS)}, "
                f"got {physics!r}"
            )
        physics = PHYSICS_PRESETS[physics]
    physics = dict(physics or {})
    unknown = sorted(set(physics) - set(PHYSICS_KEYS))
    if unknown:
        raise ValueError(f"unknown physics settings {unknown}; known: {PHYSICS_KEYS}")
    for k in ("iterations", "ls_iterations", "scan_unroll", "nconmax", "njmax"):
        v = physics.get(k)
        if k in physics and (
            isinstance(v, bool)
            or not isinstance(v, int | float)
            or int(v) != v
            or v < 1
        ):
            raise ValueError(f"physics {k} must be an integer >= 1, got {v!r}")
    if physics.get("impl", "jax") not in IMPLS:
        raise ValueError(
            f"physics impl must be one of {list(IMPLS)}, got {physics['impl']!r}"
        )
    if "graph_mode" in physics and physics["graph_mode"] not in GRAPH_MODES:
        raise ValueError(
            f"physics graph_mode must be one of {list(GRAPH_MODES)}, "
            f"got {physics['graph_mode']!r}"
        )
    warp_only = sorted({"graph_mode", "nconmax", "njmax"} & set(physics))
    if warp_only and physics.get("impl", "jax") != "warp":
        raise ValueError(
            f"physics {warp_only} apply to MJX-Warp only: add impl='warp' (--impl warp)"
        )
    if physics.get("impl") == "jax":
        del physics["impl"]  # the default, so that it does not change fingerprints
    if "jacobian" in physics and physics["jacobian"] not in _JACOBIAN:
        raise ValueError(
            f"physics jacobian must be one of {sorted(_JACOBIAN)}, "
            f"got {physics['jacobian']!r}"
        )
    if "tolerance" in physics and not physics["tolerance"] >= 0:
        raise ValueError(
            f"physics tolerance must be >= 0, got {physics['tolerance']!r}"
        )
    return physics


def apply_physics(m: mujoco.MjModel, physics: dict) -> None:
    """Sets the solver overrides of ``check_physics(physics)`` on ``m.opt``."""
    for k in ("iterations", "ls_iterations"):
        if k in physics:
            setattr(m.opt, k, int(physics[k]))
    if "tolerance" in physics:
        m.opt.tolerance = float(physics["tolerance"])
    if "jacobian" in physics:
        m.opt.jacobian = _JACOBIAN[physics["jacobian"]]


@functools.lru_cache(maxsize=8)
def load_model(world_file: str, tool_file: str, tool_body: str) -> mujoco.MjModel:
    """Returns the compiled MjModel of a composed scene (cached)."""
    return compose(world_file, tool_file, tool_body).compile()
