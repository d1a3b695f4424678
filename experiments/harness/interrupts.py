"""Ctrl-C, however it arrives: as a KeyboardInterrupt, or inside a numba kernel, where the
dispatcher turns it into ``SystemError: CPUDispatcher(...) returned a result with an exception
set`` (the KeyboardInterrupt is its context). Code that catches broad exceptions (a point's
failure as data, a stage's failure recorded) asks :func:`is_interrupt` first, so that Ctrl-C
stops the run instead of becoming one failed point."""

from __future__ import annotations

__all__ = ["is_interrupt", "reraise_interrupt"]


def is_interrupt(exc: BaseException | None) -> bool:
    """True when ``exc`` is a KeyboardInterrupt or was raised while handling one."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def reraise_interrupt(exc: BaseException) -> None:
    """Raise KeyboardInterrupt when ``exc`` is Ctrl-C in disguise (:func:`is_interrupt`)."""
    if is_interrupt(exc) and not isinstance(exc, KeyboardInterrupt):
        raise KeyboardInterrupt from None
