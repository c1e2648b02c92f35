"""Writing outputs: check a path before the work, then write it all at once.

Every file nf-pin writes (figures, HTML animations, T-S models, reports, sweep tables) goes
through :func:`write_atomically`: into a temporary file beside the target, then
:func:`os.replace`, so a reader never sees half a file and an interrupted run leaves the old one.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Callable

from nf_pin.exceptions import OutputError

__all__ = ["check_output_path", "write_atomically"]


def check_output_path(path, *, suffix: str | tuple[str, ...] | None = None) -> Path:
    """``path`` as a :class:`~pathlib.Path` that can be written, or a one-line :class:`OutputError`.

    The directory must exist and be writable, and ``path`` must not be a directory. Call this
    before any expensive work, so a long simulation is not lost to a typo in ``--out``.
    """
    if path is None or str(path) == "":
        raise OutputError("no output path given")
    p = Path(path).expanduser()
    if suffix is not None:
        allowed = (suffix,) if isinstance(suffix, str) else tuple(suffix)
        if p.suffix.lower() not in allowed:
            raise OutputError(f"output '{p}' should end in {' or '.join(allowed)}")
    if p.is_dir():
        raise OutputError(f"output '{p}' is a directory; give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"cannot write '{p}': directory '{parent}' does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write '{p}': directory '{parent}' is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputError(f"cannot write '{p}': the file exists and is read-only")
    return p


def write_atomically(path, write: Callable[[object], None] | bytes | str) -> Path:
    """Write ``path`` all at once: into a temporary file beside it, then :func:`os.replace`.

    ``write`` is the content (``bytes`` or ``str``, UTF-8) or a callable given the open binary
    temporary file. On any failure the temporary file is removed and the target is untouched.
    """
    p = check_output_path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent if str(p.parent) else ".")
    try:
        with os.fdopen(fd, "wb") as fh:
            if callable(write):
                write(fh)
            else:
                fh.write(write.encode("utf-8") if isinstance(write, str) else write)
        os.chmod(tmp, 0o644)  # mkstemp creates the file 0600; outputs are meant to be shared
        os.replace(tmp, p)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write '{p}': {exc.strerror or exc}") from None
        raise
    return p
