"""Writing outputs: check a path before the work, then write it all at once.

Every file nf-pin writes (figures, HTML animations, T-S models, reports, sweep tables) goes
through :func:`write_atomically`: into a temporary file in the target's own directory (so on the
target's own file system, whatever is mounted where), then :func:`os.replace`, so a reader never
sees half a file and an interrupted run leaves the old one.

Only regular files are written: an existing target that is a device node, a FIFO or a socket
(``--out /dev/null``, ``mkfifo out.npz``) is refused with one line, never replaced and never
written through. A symbolic link that does not resolve (a loop) is refused the same way.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path

from nf_pin.exceptions import OutputError

__all__ = ["check_output_path", "write_atomically", "OwnedFolder", "MANIFEST", "lock_folder", "unlock_folder"]


def check_output_path(path, *, suffix: str | tuple[str, ...] | None = None) -> Path:
    """``path`` as a :class:`~pathlib.Path` that can be written, or a one-line :class:`OutputError`.

    The directory must exist and be writable (tried by creating and removing a hidden probe file:
    permission bits do not tell for root, /sys or a read-only mount), and ``path``, if it exists,
    must be a regular file (not a directory, device node, FIFO or socket, nor a link that loops).
    Call this before any expensive work, so a long simulation is not lost to a typo in ``--out``.
    """
    if path is None or str(path) == "":
        raise OutputError("no output path given")
    p = Path(path).expanduser()
    if suffix is not None:
        allowed = (suffix,) if isinstance(suffix, str) else tuple(suffix)
        if p.suffix.lower() not in allowed:
            raise OutputError(f"output '{p}' should end in {' or '.join(allowed)}")
    _check_target(p)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"cannot write '{p}': directory '{parent}' does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write '{p}': directory '{parent}' is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputError(f"cannot write '{p}': the file exists and is read-only")
    try:  # os.access says yes to root everywhere (/sys, /proc, read-only mounts): try for real
        fd, probe = tempfile.mkstemp(prefix=f".{p.name[:200]}.", suffix=".probe", dir=parent)
    except OSError as exc:
        raise OutputError(f"cannot write '{p}': {exc.strerror or exc} (directory '{parent}')") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)
    return p


_KINDS = ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISSOCK, "a socket"))


def _check_target(p: Path) -> None:
    """Refuse a directory, a device node, a FIFO, a socket, or a link that does not resolve, at ``p``."""
    try:
        st = os.stat(p)  # follows links: a link to /dev/null is /dev/null
    except FileNotFoundError:  # new (or a dangling link, which os.replace replaces by the file)
        return
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise OutputError(f"cannot write '{p}': it is a symbolic link that loops; remove it or choose "
                              "another path") from None
        raise OutputError(f"cannot write '{p}': {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise OutputError(f"output '{p}' is a directory; give a file name")
    for test, kind in _KINDS:
        if test(st.st_mode):
            raise OutputError(f"output '{p}' exists and is {kind}, not a regular file: nf-pin writes only regular "
                              "files; choose another path")


def write_atomically(path, write: Callable[[object], None] | bytes | str) -> Path:
    """Write ``path`` all at once: into a temporary file beside it, then :func:`os.replace`.

    ``write`` is the content (``bytes`` or ``str``, UTF-8) or a callable given the open binary
    temporary file. On any failure the temporary file is removed and the target is untouched.
    """
    p = check_output_path(path)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name[:200]}.", suffix=".tmp", dir=p.parent if str(p.parent) else ".")
        with os.fdopen(fd, "wb") as fh:
            if callable(write):
                write(fh)
            else:
                fh.write(write.encode("utf-8") if isinstance(write, str) else write)
        os.chmod(tmp, 0o644)  # mkstemp creates the file 0600; outputs are meant to be shared
        os.replace(tmp, p)
    except BaseException as exc:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write '{p}': {exc.strerror or exc}") from None
        raise
    return p


#: The manifest an :class:`OwnedFolder` keeps: which files in the folder nf-pin wrote.
MANIFEST = ".nf-pin-manifest.json"
_STAGING_MARK = ".nf-pin-staging"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


#: Lock files of the output folders this process holds: lock path -> open descriptor.
_HELD: dict[str, int] = {}


def lock_folder(out, lock_path) -> Path:
    """Lock the output folder ``out`` for this process with ``fcntl.flock`` on ``lock_path``.

    Another process holding it is a one-line :class:`OutputError` naming its pid, at once (no
    wait). Re-entrant within a process (a check before the run, then the run). The lock is
    released by :func:`unlock_folder`, or by the kernel when the process ends.
    """
    lock_path = Path(lock_path)
    key = str(lock_path)
    if key in _HELD:
        return lock_path
    for _ in range(10):  # the holder removes the file when done: lock the file that is at the path now
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise OutputError(f"cannot lock {out}: {exc.strerror or exc}; choose a writable --out") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            except OSError:
                holder = "?"
            os.close(fd)
            raise OutputError(f"--out {out} is being written by another nf-pin run (process {holder}): "
                              "wait for it to finish or choose another folder") from None
        try:
            same = os.stat(lock_path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # removed (or replaced) between our open and our lock: try again
    else:  # pragma: no cover - ten removals in a row
        raise OutputError(f"cannot lock {out}: its lock file keeps changing; try again")
    os.ftruncate(fd, 0)
    os.pwrite(fd, str(os.getpid()).encode(), 0)
    _HELD[key] = fd
    return lock_path


def unlock_folder(lock_path) -> None:
    """Release a lock of :func:`lock_folder` and remove its file (nothing if this process does not hold it)."""
    fd = _HELD.pop(str(lock_path), None)
    if fd is not None:
        with contextlib.suppress(OSError):
            os.unlink(lock_path)  # while still locked: a waiter then sees another file and retries
        with contextlib.suppress(OSError):
            os.close(fd)


class OwnedFolder:
    """An output folder a command fills with its own files, never touching anyone else's.

    ``out`` must be new, empty, or a folder this kind of command wrote before (recognised by
    :data:`MANIFEST`, which lists the files it wrote); anything else is refused with a one-line
    :class:`OutputError`. Files are built in a hidden staging folder and moved in one by one with
    :func:`os.replace` (each file is whole at every instant); the manifest is written before the
    moves (listing old and new files) and after them, so that an interrupted run still knows
    which files are its own. Staging folders left by a killed run (their owner process gone) are
    removed by the next run.

    - **A rerun keeps the earlier run's other files.** Files of a previous run that the new one
      does not write again (``fig4.png`` of a run with more scenarios) are kept and stay listed in
      the manifest as nf-pin's; :attr:`kept` names them after :meth:`commit`. Other files are never
      touched.
    - **One run at a time.** The folder is locked (``fcntl.flock`` on a hidden lock file beside it,
      ``.NAME.nf-pin-lock``, removed at the end) from the check to the end of :meth:`commit`: a
      second run into the same folder is refused at once with one line naming the process that
      holds it.
    - **Any mount point.** The staging folder is on ``out``'s own file system: beside ``out``
      normally, inside it (hidden) when ``out`` is a mount point, so the final :func:`os.replace`
      never crosses devices; the staging place is tried for writing here, before any work.

    Use::

        folder = OwnedFolder(out, kind="reproduce")   # checks, locks, cleans stale staging
        with folder.staging() as tmp:                  # write files into tmp ...
            ...
        folder.commit(tmp)                             # ... then move them in (and unlock)
    """

    def __init__(self, out, *, kind: str) -> None:
        self.out = Path(out).expanduser()
        self.kind = kind
        self.kept: list[str] = []
        try:
            self.out.stat()
        except FileNotFoundError:
            pass
        except OSError as exc:  # a link loop, a path through a file
            raise OutputError(f"--out {self.out}: {exc.strerror or exc}; choose a folder path") from None
        if self.out.exists() and not self.out.is_dir():
            raise OutputError(f"--out {self.out} exists and is not a folder: choose a folder path")
        self.parent = self.out.resolve().parent
        # where staging happens: on out's own file system (inside out when out is a mount point)
        self.stage_in = self.out.resolve() if self.out.is_dir() and _other_device(self.out, self.parent) \
            else self.parent
        self._probe()
        self._lock()
        self.previous: list[str] = []
        if self.out.is_dir():
            manifest = self.out / MANIFEST
            if manifest.is_file():
                try:
                    data = json.loads(manifest.read_text())
                    self.previous = [str(f) for f in data.get("files", [])]
                    owner = data.get("kind")
                except (OSError, ValueError, AttributeError, RecursionError):
                    self.release()
                    raise OutputError(f"{manifest} is unreadable: remove it only if nf-pin wrote {self.out}, "
                                      "or choose another --out") from None
                if owner != kind:
                    self.release()
                    raise OutputError(f"--out {self.out} holds the results of `nf-pin {owner}`, not of "
                                      f"`nf-pin {kind}`: choose another folder")
            else:
                others = sorted(p.name for p in self.out.iterdir() if not self._is_staging_name(p.name))
                if others:
                    self.release()
                    shown = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
                    raise OutputError(f"--out {self.out} is not empty and was not written by nf-pin ({shown}): "
                                      "choose a new or empty folder")
        self._remove_stale_staging()

    # ------------------------------------------------------------------ checks and lock
    def _is_staging_name(self, name: str) -> bool:
        return name.startswith(f".{self.out.name}.partial-") or name == self.lock_path.name

    def _probe(self) -> None:
        """Create and remove a folder where staging will happen: refuse now what would fail after the work."""
        place = self.stage_in
        while not place.exists() and place != place.parent:  # out's parents are created by the run
            place = place.parent
        try:
            probe = tempfile.mkdtemp(prefix=f".{self.out.name}.probe-", dir=place)
        except OSError as exc:
            raise OutputError(f"cannot write into {place}: {exc.strerror or exc}; choose a writable --out") from None
        with contextlib.suppress(OSError):
            os.rmdir(probe)

    @property
    def lock_path(self) -> Path:
        """The hidden lock file of ``out`` (beside it; inside it when ``out`` is a mount point)."""
        return self.stage_in / f".{self.out.name}.nf-pin-lock"

    def _lock(self) -> None:
        if not self.lock_path.parent.exists():
            return  # nothing to lock yet: the parents are created by the run; staging() locks then
        lock_folder(self.out, self.lock_path)

    def release(self) -> None:
        """Unlock ``out`` (done by :meth:`commit` and by a failed :meth:`staging`)."""
        unlock_folder(self.lock_path)

    def _remove_stale_staging(self) -> None:
        try:
            candidates = list(self.stage_in.glob(f".{self.out.name}.partial-*"))
        except OSError:
            return
        for d in candidates:
            mark = d / _STAGING_MARK
            try:
                pid = int(mark.read_text().strip())
            except (OSError, ValueError):
                continue  # not a staging folder of ours: leave it
            if not _pid_alive(pid):
                shutil.rmtree(d, ignore_errors=True)

    # ------------------------------------------------------------------ writing
    @contextlib.contextmanager
    def staging(self):
        """A new hidden staging folder on ``out``'s file system (removed, and ``out`` unlocked, if the block raises)."""
        try:
            self.stage_in.mkdir(parents=True, exist_ok=True)
            self._lock()
            tmp = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.partial-{os.getpid()}-", dir=self.stage_in))
            (tmp / _STAGING_MARK).write_text(str(os.getpid()))
        except OSError as exc:
            self.release()
            raise OutputError(f"cannot write into {self.stage_in}: {exc.strerror}; choose a writable --out") from None
        except BaseException:
            self.release()
            raise
        try:
            yield tmp
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            self.release()
            raise

    def _write_manifest(self, files) -> None:
        write_atomically(self.out / MANIFEST, json.dumps({"kind": self.kind, "files": sorted(files)}, indent=1))

    def commit(self, tmp: Path) -> list[Path]:
        """Move every file of ``tmp`` into ``out``; returns their new paths. ``tmp`` is removed, ``out`` unlocked.

        Files of the previous run that this one did not write are kept (listed in :attr:`kept`).
        """
        tmp = Path(tmp)
        names = sorted(p.name for p in tmp.iterdir() if p.is_file() and p.name != _STAGING_MARK)
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            self._write_manifest(set(self.previous) | set(names))
            for name in names:
                os.replace(tmp / name, self.out / name)
            self.kept = sorted(f for f in set(self.previous) - set(names)
                               if "/" not in f and f != MANIFEST and (self.out / f).is_file())
            self._write_manifest(set(names) | set(self.kept))
        except OSError as exc:
            raise OutputError(f"cannot write into {self.out}: {exc.strerror or exc}") from None
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
            self.release()
        return [self.out / n for n in names]


def _other_device(path: Path, parent: Path) -> bool:
    """Whether ``path`` is on another file system than ``parent`` (``path`` is a mount point)."""
    try:
        return os.stat(path).st_dev != os.stat(parent).st_dev
    except OSError:
        return False
