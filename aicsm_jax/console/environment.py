"""What the console checks of the machine before a command: the environment
variables the package cannot run under, and the versions ``--version`` shows."""

from __future__ import annotations

import os

from aicsm_jax.console.errors import fail

# MuJoCo's accepted MUJOCO_GL values on Linux (mujoco/rendering/classic/gl_context)
_MUJOCO_GL = ("", "egl", "osmesa", "glfw", "glx", "enable", "enabled", "on", "true")
_MUJOCO_GL += ("1", "disable", "disabled", "off", "false", "0")
_TRUE = ("1", "true", "yes", "on", "t", "y")


def version() -> str:
    """``--version``'s line: the package's version and its engines' (metadata
    only: no JAX imported)."""
    import importlib.metadata as md

    from aicsm_jax._version import __version__

    def v(name):
        try:
            return md.version(name)
        except md.PackageNotFoundError:
            return "not installed"

    return (
        f"aicsm-jax {__version__} (jax {v('jax')}, jaxlib {v('jaxlib')}, "
        f"mujoco {v('mujoco')}, mujoco-mjx {v('mujoco-mjx')})"
    )


def check_environment() -> None:
    """Refuses, in one line and before anything is written, environment
    settings the package cannot run under: JAX_ENABLE_X64 (everything is
    float32: the studies, their fingerprints and the compiled loops), an
    invalid MUJOCO_GL (MuJoCo refuses to import), a JAX_PLATFORMS that JAX
    cannot start (e.g. cuda on a machine without a GPU)."""
    x64 = os.environ.get("JAX_ENABLE_X64", "").strip().lower()
    if x64 in _TRUE:
        fail(
            f"JAX_ENABLE_X64={os.environ['JAX_ENABLE_X64']} is set; aicsm_jax runs "
            "in float32 (its studies and fingerprints assume it): unset it"
        )
    gl = os.environ.get("MUJOCO_GL", "").strip().lower()
    if gl not in _MUJOCO_GL:
        fail(
            f"MUJOCO_GL={os.environ['MUJOCO_GL']} is not a value MuJoCo accepts: "
            "use egl, osmesa or glfw, or unset it"
        )
    platforms = os.environ.get("JAX_PLATFORMS", "").strip().lower()
    if platforms and set(platforms.split(",")) - {"cpu"}:
        import jax

        try:
            jax.devices()
        except Exception as e:  # noqa: BLE001 - JAX raises many kinds here
            why = (str(e).strip().splitlines() or [type(e).__name__])[0][:200]
            fail(
                f"JAX_PLATFORMS={os.environ['JAX_PLATFORMS']} but JAX cannot start "
                f"it ({why}); unset JAX_PLATFORMS or set JAX_PLATFORMS=cpu on "
                "this machine"
            )
