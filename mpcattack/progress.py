"""Progress bars (tqdm) for the long phases that have no caller-given ``progress`` flag: the
NLP compile and the closed loop of an attack. ``enable(None)`` (the default) shows them on a
terminal only; the command line turns them off for ``--json``."""

from __future__ import annotations

from tqdm import tqdm

_enabled: bool | None = None


def enable(flag: bool | None) -> None:
    """True: always show; False: never; None: on a terminal only."""
    global _enabled
    _enabled = flag


def bar(total: int | None, desc: str | None) -> tqdm:
    """A transient progress bar (it clears itself when closed); none with ``desc`` None."""
    return tqdm(total=total, desc=desc, leave=False,
                disable=True if desc is None else None if _enabled is None else not _enabled)
