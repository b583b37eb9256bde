"""How Ctrl-C and SIGTERM stop a command: one ``Signals`` per ``main`` call.

A first Ctrl-C or SIGTERM raises KeyboardInterrupt where the program is; the
signal is remembered, so that an interrupt something swallowed still ends the
command with 128 + its number. While a command's extensions (JAX's, MuJoCo's)
are imported, after parsing, a signal is only remembered (``deferring``):
interrupting an extension's start can crash the interpreter. It takes effect
once they are in.
"""

from __future__ import annotations

import contextlib
import signal
import sys

_STOPPING = (signal.SIGINT, signal.SIGTERM)


class Signals:
    """The signals one command received, and the handlers it replaced.

    Used as a context manager around a command: entering installs the
    handlers; leaving restores the ones found (called in-process, ``main``
    leaves them as they were), or, once a signal came, ignores further ones
    (a second Ctrl-C while stopping must not print a traceback).
    """

    _active: Signals | None = None

    def __init__(self) -> None:
        self.received: list[int] = []
        self.deferred = False
        self._previous: dict = {}

    @classmethod
    def active(cls) -> Signals:
        """The ``Signals`` of the command running (an empty one outside any)."""
        return cls._active if cls._active is not None else cls()

    def __enter__(self) -> Signals:
        Signals._active = self
        for sig in _STOPPING:
            try:
                self._previous[sig] = signal.signal(sig, self._on_signal)
            except ValueError:  # not the main thread: leave the handlers as they are
                return self
        self._previous["unraisable"] = sys.unraisablehook
        sys.unraisablehook = self._unraisable
        return self

    def __exit__(self, *exc) -> None:
        if self.received:
            self._ignore()
        else:
            self._restore()
        Signals._active = None

    @contextlib.contextmanager
    def deferring(self):
        """Signals in the block are only remembered (see the module docstring)."""
        self.deferred = True
        try:
            yield
        finally:
            self.deferred = False

    @property
    def by_sigterm(self) -> bool:
        """Whether the first signal was SIGTERM (rather than Ctrl-C)."""
        return self.received[:1] == [signal.SIGTERM]

    def status(self) -> int:
        """The exit status of a stopped command: 128 + the first signal."""
        return 128 + (self.received[0] if self.received else signal.SIGINT)

    def _on_signal(self, signum, frame) -> None:
        self.received.append(signum)
        if not self.deferred:
            raise KeyboardInterrupt

    def _unraisable(self, hook_args) -> None:
        """An interrupt raised where Python ignores exceptions (a gc callback, a
        ``__del__``) is sent again a moment later, so that it stops the command."""
        if isinstance(hook_args.exc_value, KeyboardInterrupt) and self.received:
            import os
            import threading

            threading.Timer(0.05, os.kill, (os.getpid(), self.received[0])).start()
            return
        sys.__unraisablehook__(hook_args)

    def _restore(self) -> None:
        for sig, handler in self._previous.items():
            if sig == "unraisable":
                sys.unraisablehook = handler
            else:
                signal.signal(sig, handler)
        self._previous.clear()

    def _ignore(self) -> None:
        for sig in _STOPPING:
            try:
                signal.signal(sig, signal.SIG_IGN)
            except ValueError:
                return
