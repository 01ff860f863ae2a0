"""Interrupts (Ctrl-C, SIGTERM) that compiled code hands back wrapped.

A signal handler that raises while numba-compiled code is calling back into Python (loading its cache, say) has
its exception reported as a ``SystemError`` whose cause is the interrupt; :func:`interrupt_behind` finds it, so
the command ends as an interrupt (status 130, everything recorded kept) and not with a traceback.
"""

from __future__ import annotations


def interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The interrupt ``exc`` is or wraps (through its causes and contexts), or None."""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, KeyboardInterrupt):
            return seen
        seen = seen.__cause__ or seen.__context__
    return None
