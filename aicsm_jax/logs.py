"""The package's messages: one logger tree, ``aicsm_jax``, and where it goes.

Library modules write their notices through ``logging.getLogger(__name__)``, a
child of ``aicsm_jax``: INFO for what a run is doing ("already done",
"reusing seeds ..."), WARNING for what a result must be read with (diverged
rollouts, no compilation cache). By default the ``aicsm_jax`` logger has one
handler of its own, ``ConsoleHandler``: INFO lines on standard output,
warnings and errors on standard error, the message alone, as the console
scripts have always printed them, so the Python API and the console say the
same. ``route(handler)`` sends the messages elsewhere instead (a file, a
notebook's own logging set-up); ``route(None)`` leaves them to the logging
tree (``propagate``), where the application's configuration decides.

Progress (a study's bar and lines, ``render``'s stages) is not a log: it goes
where the ``progress`` argument of the function says.
"""

from __future__ import annotations

import logging
import sys

ROOT = "aicsm_jax"


class ConsoleHandler(logging.Handler):
    """INFO and below on ``sys.stdout``, WARNING and above on ``sys.stderr``
    (both looked up at each message, so a redirected stream is followed)."""

    def emit(self, record: logging.LogRecord) -> None:
        stream = sys.stderr if record.levelno >= logging.WARNING else sys.stdout
        try:
            stream.write(self.format(record) + "\n")
            stream.flush()
        except Exception:  # noqa: BLE001 - logging's own rule: never raise
            self.handleError(record)


def route(handler: logging.Handler | None) -> None:
    """Sends the package's messages to ``handler`` alone (None: to the logging
    tree above ``aicsm_jax``, through ``propagate``)."""
    log = logging.getLogger(ROOT)
    for h in list(log.handlers):
        log.removeHandler(h)
    if handler is None:
        log.propagate = True
        return
    log.addHandler(handler)
    log.propagate = False


def _default() -> None:
    log = logging.getLogger(ROOT)
    if not log.handlers:
        handler = ConsoleHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        route(handler)
        log.setLevel(logging.INFO)


_default()
