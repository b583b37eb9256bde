"""The ``aicsm-jax`` console script: run, plot, export, rollout, render, experiment.

Stdout holds only each command's result (JSON, CSV, or the paths it wrote);
progress, notices and errors go to stderr. Errors a user can fix are one line
(``error: ...``, exit status 1), never a traceback; a usage error exits with 2
(argparse), Ctrl-C with 130 and SIGTERM with 143. The pieces live in
``aicsm_jax.console``; this module is the entry ``pyproject.toml`` names.
"""

from __future__ import annotations

import importlib
import sys

from aicsm_jax._flags import docstring_attributes
from aicsm_jax.console.cmd_scene import RENDER_NEEDS
from aicsm_jax.console.environment import check_environment
from aicsm_jax.console.parser import (
    COMMANDS,
    LOGGERS,
    TASKS,
    WARP_NOTE,
    build_parser,
)
from aicsm_jax.console.parser import top_parser as _top_parser
from aicsm_jax.console.signals import Signals

# What a command imports first (deferring signals); the others need JAX and MuJoCo.
_EXTENSIONS = {"plot": ("numpy", "matplotlib"), "export": ("numpy",)}

__all__ = ["COMMANDS", "LOGGERS", "RENDER_NEEDS", "TASKS", "WARP_NOTE", "build_parser"]
__all__ += ["docstring_attributes", "main"]


def main(argv=None) -> int:
    """Runs the command ``argv`` names; returns its exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if a in COMMANDS), None)
    if command is None:  # --version, --help or a usage error: no JAX imported
        p, sub = _top_parser()
        for name, text in COMMANDS.items():
            sub.add_parser(name, help=text)
        p.parse_args(argv)  # exits: no command was given
    args = None
    with Signals() as signals:
        try:
            # A signal while parsing (a task flag's check may import JAX) or
            # while the extensions are imported is only remembered, then stops
            # the command once they are in: interrupting an import can crash it.
            with signals.deferring():
                parsed = build_parser().parse_args(argv)  # --help exits: no JAX
                check_environment()  # before the command's MuJoCo or JAX
                for name in _EXTENSIONS.get(command, ("jax", "mujoco")):
                    importlib.import_module(name)
            if signals.received:
                raise KeyboardInterrupt
            args = parsed
            if getattr(args, "impl", None) == "warp":
                print(WARP_NOTE, file=sys.stderr)
            rc = args.fn(args)
        except (KeyboardInterrupt, Exception):
            # After a signal, whatever comes up is its consequence (an extension
            # being imported turns it into an ImportError): not a traceback.
            if not signals.received:
                raise
            print(
                "interrupted" + ("; nothing was written" if args is None else ""),
                file=sys.stderr,
            )
            return signals.status()
    if signals.received:  # an interrupt that something caught: never a silent rc 0
        print("interrupted", file=sys.stderr)
        return signals.status()
    return rc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
