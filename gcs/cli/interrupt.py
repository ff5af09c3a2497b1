"""Ctrl-C raised as :class:`KeyboardInterrupt` only where the code it interrupts can pass it on.

Python's own SIGINT handler raises ``KeyboardInterrupt`` in whatever Python code runs when the signal comes. In some
places the interpreter does not pass an exception on to the caller: raised inside a weakref callback or a
``__del__`` it is printed ("Exception ignored in ...", with a traceback) and dropped; raised inside a descriptor's
``__set_name__`` while a class is created (Python 3.11) it becomes a ``RuntimeError``; raised inside numba's compiler
or llvmlite it is dropped or leaves half-built objects whose ``__del__`` prints a traceback. A Ctrl-C at such a moment
(seen: matplotlib's import at the start of the figures, a weakref callback while drawing them) ended ``fwswarm sim``
with a traceback and exit status 1 instead of one line and 130.

:class:`SafeInterrupt` is the SIGINT handler that records the Ctrl-C and raises ``KeyboardInterrupt`` at once unless
the interrupted code is one of those places (:func:`unsafe_to_raise`), or an import is in progress (module code runs
class bodies, and an import is short); then it tries again every 50 ms (SIGALRM) until it is. Should a raise still
land where the interpreter drops it (an interpreter callback not recognised by its frames), the process's
unraisable hook sees it, prints nothing and tries again; after a Ctrl-C it prints no other unraisable exception
either (the ``__del__`` of an object whose construction the Ctrl-C cut short).

``fwswarm`` installs one for the whole command (:func:`gcs.cli.main.main`, as a program); a command that needs a
Ctrl-C to be something else installs its own signal handlers meanwhile (``fwswarm run``, ``vehicles``, ``gcs``).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from types import FrameType
from typing import Any

__all__ = ["SafeInterrupt", "unsafe_to_raise", "RETRY_S"]

RETRY_S = 0.05
"""Seconds between two tries to raise a Ctrl-C that arrived in a place where it could not be raised."""

_CALLBACK_NAMES = frozenset({"__del__", "__set_name__"})
"""Functions the interpreter calls and whose exceptions it does not pass on as raised (dropped, or wrapped)."""
_CALLBACK_FILES = tuple(f"{os.sep}{name}.py" for name in ("weakref", "_weakrefset"))
"""Modules whose functions run as weakref callbacks (an exception there is printed and dropped)."""


def unsafe_to_raise(frame: FrameType | None) -> bool:
    """True if an exception raised in ``frame`` (the code a signal interrupted) might not reach its callers as
    raised: ``frame`` or a caller of it is numba's or llvmlite's Python code, the import system's (an import in
    progress), a ``__del__``, a ``__set_name__`` or a weakref callback of the standard library."""
    sep = os.sep
    while frame is not None:
        code = frame.f_code
        name = code.co_filename
        if (f"{sep}llvmlite{sep}" in name or f"{sep}numba{sep}" in name or name.startswith("<frozen importlib")
                or code.co_name in _CALLBACK_NAMES or name.endswith(_CALLBACK_FILES)):
            return True
        frame = frame.f_back
    return False


class SafeInterrupt:
    """A SIGINT handler that raises ``KeyboardInterrupt`` only where it can be caught (module docstring).

    Attributes:
        got: the SIGINTs received (empty: no Ctrl-C yet).
    """

    _current: SafeInterrupt | None = None

    def __init__(self) -> None:
        self.got: list[int] = []
        self._pending = False
        """A Ctrl-C not raised yet (waiting for a safe place)."""
        self._previous: dict[int, Any] = {}
        self._hook: Any = None
        self._installed = False
        self._outer: SafeInterrupt | None = None

    @classmethod
    def current(cls) -> SafeInterrupt | None:
        """The installed instance (None: none)."""
        return cls._current

    def install(self) -> SafeInterrupt:
        """Handle SIGINT (and SIGALRM, for the retries) from now on; main thread only (elsewhere nothing changes,
        as Python runs signal handlers in the main thread only)."""
        if threading.current_thread() is not threading.main_thread() or self._installed:
            return self
        self._previous = {signal.SIGINT: signal.signal(signal.SIGINT, self._on_sigint),
                          signal.SIGALRM: signal.signal(signal.SIGALRM, self._on_alarm)}
        self._hook = sys.unraisablehook
        sys.unraisablehook = self._unraisable
        self._installed = True
        self._outer = SafeInterrupt._current
        SafeInterrupt._current = self
        return self

    def restore(self) -> None:
        """Put back the handlers found by :meth:`install` and cancel a pending retry."""
        if not self._installed:
            return
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        for sig, h in self._previous.items():
            signal.signal(sig, h)
        sys.unraisablehook = self._hook
        self._installed = False
        SafeInterrupt._current = self._outer

    def checkpoint(self) -> None:
        """Raise ``KeyboardInterrupt`` if a Ctrl-C came (a place to stop that is always safe; and one that
        library code swallowed anyway stops the command here)."""
        if self.got:
            self._raise()

    def _raise(self) -> None:
        """Raise the Ctrl-C (once: a retry still due is cancelled)."""
        if self._pending and self._installed:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
        self._pending = False
        raise KeyboardInterrupt

    def _raise_when_safe(self, frame: FrameType | None) -> None:
        if unsafe_to_raise(frame):
            signal.setitimer(signal.ITIMER_REAL, RETRY_S)
            return
        self._raise()

    def _on_sigint(self, signum: int, frame: FrameType | None) -> None:
        self.got.append(signum)
        self._pending = True
        self._raise_when_safe(frame)

    def _on_alarm(self, signum: int, frame: FrameType | None) -> None:
        if self._pending:
            self._raise_when_safe(frame)

    def _unraisable(self, unraisable: Any) -> None:
        """An exception the interpreter could not raise. A ``KeyboardInterrupt`` of ours (a callback not recognised by
        its frames): nothing printed, raised again on the next try. Anything else after a Ctrl-C: nothing printed
        either -- the ``__del__`` of an object whose construction the Ctrl-C cut short (seen: pyparsing's
        ``Forward.__del__``, "AttributeError: 'Forward' object has no attribute 'expr'", after the one line of an
        interrupted ``fwswarm sim``); the command is on its way out. Before a Ctrl-C: the previous hook."""
        if self.got and isinstance(unraisable.exc_value, KeyboardInterrupt):
            self._pending = True
            signal.setitimer(signal.ITIMER_REAL, RETRY_S)
            return
        if self.got:
            return
        self._hook(unraisable)
