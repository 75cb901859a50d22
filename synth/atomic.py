"""Replacing a folder atomically, under a lock, with recovery after a crash.

A run writes its new folder into a staging folder ``.NAME.synth-new-*`` beside the target,
then swaps it into place:

* On Linux the swap is one ``renameat2(RENAME_EXCHANGE)`` call: the target and the staging
  folder trade places in one step, so ``target`` holds the old content or the new at every
  instant, even under SIGKILL. The staging folder then holds the old content and is removed.
* Where RENAME_EXCHANGE is missing (another OS, an old kernel, a file system without it),
  the fallback is two renames: the target is moved aside to ``.NAME.synth-old-*`` and the
  staging folder renamed into place. A kill between the two leaves no target for a moment;
  the next run restores the old folder (below).

Every run on one target holds ``fcntl.flock`` on ``.NAME.synth-lock`` beside it, so two runs
serialize (the second waits up to ``$SYNTH_LOCK_TIMEOUT`` seconds, default 600, then refuses).
The lock file also carries a journal: the names of the staging and moved-aside folders the
current run made. The journal is the marker that a hidden folder is synth's: on taking the
lock, a run restores a moved-aside folder when the target is missing, and removes the other
leftover folders that the journal names, provided the caller's ``is_own`` check finds only
synth's files in them. A folder the journal does not name is never touched.
"""

from __future__ import annotations

import ctypes
import errno
import json
import os
import platform
import secrets
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from synth.errors import OutputError

AT_FDCWD = -100
RENAME_EXCHANGE = 2
# renameat2's syscall number, for a libc older than glibc 2.28 that lacks the wrapper.
_SYS_RENAMEAT2 = {"x86_64": 316, "aarch64": 276, "armv7l": 382, "i686": 353, "ppc64le": 357, "s390x": 347}
LOCK_TIMEOUT = 600.0

OwnCheck = Callable[[Path], bool]
# The files by which a folder is recognised as synth's: removed last, so that a folder whose
# removal a kill interrupted is still recognised by the next run.
MARKERS = ("manifest.json", "summary.json")


def remove_tree(path: Path) -> None:
    """Remove ``path`` (a folder of synth's), its marker files last; symlinks are unlinked,
    never followed."""
    path = Path(path)
    for root, dirs, files in os.walk(path, topdown=False):
        for f in files:
            if not (root == str(path) and f in MARKERS):
                os.unlink(os.path.join(root, f))
        for d in dirs:
            sub = os.path.join(root, d)
            os.unlink(sub) if os.path.islink(sub) else os.rmdir(sub)
    for m in MARKERS:
        (path / m).unlink(missing_ok=True)
    os.rmdir(path)


def _libc():
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:  # pragma: no cover - no C library to speak of
        return None


def exchange(a: Path, b: Path) -> bool:
    """Swap the names ``a`` and ``b`` in one step; False when the system cannot do that."""
    if platform.system() != "Linux":
        return False
    libc = _libc()
    if libc is None:
        return False
    pa, pb = os.fsencode(a), os.fsencode(b)
    fn = getattr(libc, "renameat2", None)
    if fn is not None:
        rc = fn(AT_FDCWD, pa, AT_FDCWD, pb, RENAME_EXCHANGE)
    elif platform.machine() in _SYS_RENAMEAT2:
        rc = libc.syscall(_SYS_RENAMEAT2[platform.machine()], AT_FDCWD, pa, AT_FDCWD, pb, RENAME_EXCHANGE)
    else:
        return False
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EPERM):
        return False        # not supported here: the caller falls back to two renames
    raise OSError(err, os.strerror(err), str(a), None, str(b))


# ----------------------------------------------------------------------------- lock + journal

def _lock_path(target: Path) -> Path:
    return target.parent / f".{target.name}.synth-lock"


def _read_journal(fd: int) -> dict:
    data = os.pread(fd, 1 << 16, 0)
    try:
        # raw_decode: a shorter journal written over a longer one leaves a tail; ignore it.
        journal, _ = json.JSONDecoder().raw_decode(data.decode("utf-8"))
        return {"new": [str(n) for n in journal.get("new", [])], "old": [str(n) for n in journal.get("old", [])]}
    except (ValueError, AttributeError, TypeError):
        return {"new": [], "old": []}


def _write_journal(fd: int, journal: dict) -> None:
    # One pwrite, then the truncate: a kill between them leaves a readable journal.
    data = json.dumps(journal).encode("utf-8")
    os.pwrite(fd, data, 0)
    os.ftruncate(fd, len(data))


class Swap:
    """A locked swap of one target folder; made by :func:`locked_target`."""

    def __init__(self, target: Path, fd: int, is_own: OwnCheck) -> None:
        self.target = target
        self._fd = fd
        self._is_own = is_own
        self._journal = _read_journal(fd)

    def _record(self, kind: str, name: str, add: bool) -> None:
        names = self._journal[kind]
        if add:
            names.append(name)
        elif name in names:
            names.remove(name)
        _write_journal(self._fd, self._journal)

    def _ours(self, name: str) -> Path | None:
        """A journal entry as a path beside the target, or None if it is not a plain name."""
        prefix = f".{self.target.name}.synth-"
        if "/" in name or os.sep in name or not name.startswith(prefix):
            return None
        return self.target.parent / name

    def recover(self) -> None:
        """Restore or remove what an interrupted run left (see the module docstring)."""
        for name in list(self._journal["old"]):
            path = self._ours(name)
            if path is not None and path.is_dir() and not path.is_symlink() and not os.path.lexists(self.target):
                os.rename(path, self.target)
                self._record("old", name, False)
        for kind in ("old", "new"):
            for name in list(self._journal[kind]):
                path = self._ours(name)
                if path is not None and path.is_dir() and not path.is_symlink():
                    if not self.remove_if_own(path):
                        continue    # something foreign in it: keep it, and keep its entry
                self._record(kind, name, False)

    def remove_if_own(self, path: Path) -> bool:
        """Remove ``path`` if it holds only synth's files; True when it is gone."""
        if self._is_own(path):
            remove_tree(path)
            return True
        return False

    def staging(self) -> Path:
        """A new empty staging folder beside the target, recorded in the journal first (so
        that a kill right after the mkdir still leaves a folder the next run recognises)."""
        for _ in range(100):
            tmp = self.target.parent / f".{self.target.name}.synth-new-{secrets.token_hex(6)}"
            self._record("new", tmp.name, True)
            try:
                os.mkdir(tmp, 0o700)
                return tmp
            except FileExistsError:
                self._record("new", tmp.name, False)
            except OSError as exc:
                self._record("new", tmp.name, False)
                raise OutputError(f"cannot create a folder in {self.target.parent}: {exc.strerror}") from None
        raise OutputError(f"cannot create a staging folder in {self.target.parent}")

    def discard(self, tmp: Path) -> None:
        """Remove a staging folder this run made and did not swap in (its files are synth's)."""
        try:
            remove_tree(tmp)
        except OSError:
            pass            # left for the next run's recovery: it is in the journal
        if not tmp.exists():
            self._record("new", tmp.name, False)

    def swap(self, tmp: Path) -> Path | None:
        """Put ``tmp`` in place of the target. Returns the folder now holding the old
        content when it could not be removed (it held foreign files), else None."""
        if not os.path.lexists(self.target):
            os.rename(tmp, self.target)
            self._record("new", tmp.name, False)
            return None
        if exchange(tmp, self.target):
            old = tmp               # now holds the previous content
            kind = "new"
        else:
            old = self.target.parent / f".{self.target.name}.synth-old-{secrets.token_hex(6)}"
            self._record("old", old.name, True)
            os.rename(self.target, old)
            try:
                os.rename(tmp, self.target)
            except OSError:
                os.rename(old, self.target)
                self._record("old", old.name, False)
                raise
            self._record("new", tmp.name, False)
            kind = "old"
        # Someone may have put files into the target while this run worked: re-check.
        if self.remove_if_own(old):
            self._record(kind, old.name, False)
            return None
        return old


@contextmanager
def locked_target(target: Path, is_own: OwnCheck, *, timeout: float | None = None) -> Iterator[Swap]:
    """Hold the lock on ``target``; recover leftovers of interrupted runs first."""
    import fcntl

    target = Path(target)
    if timeout is None:
        try:
            timeout = float(os.environ.get("SYNTH_LOCK_TIMEOUT", LOCK_TIMEOUT))
        except ValueError:
            timeout = LOCK_TIMEOUT
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(_lock_path(target), os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o600)
    except OSError as exc:
        raise OutputError(f"cannot create the lock file {_lock_path(target)}: {exc.strerror}") from None
    try:
        deadline = time.monotonic() + timeout
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    raise OutputError(f"another synth run is writing {target} (it holds "
                                      f"{_lock_path(target)}); wait for it to finish, or choose another "
                                      "--out") from None
                time.sleep(0.05)
        swap = Swap(target, fd, is_own)
        try:
            swap.recover()
        except OSError as exc:
            raise OutputError(f"cannot recover {target} from an interrupted run: {exc}") from None
        yield swap
    finally:
        os.close(fd)       # releases the lock



@contextmanager
def staged_write(target: Path, is_own: OwnCheck, check: Callable[[], None], kept_note: str) -> Iterator[Path]:
    """Write a folder the one safe way: ``check()`` it, take its lock, ``check()`` again (no other
    run can change it now), yield a staging folder for the caller to fill, then swap that folder
    into place, or discard it if the body failed. ``kept_note`` (formatted with ``target`` and
    ``kept``) is the error when foreign files appeared in the old folder while it ran."""
    target = Path(target)

    probe(target)
    try:
        check()
    except OutputError:
        # Unlocked, check() can catch another run mid-swap (files of one package, manifest of the
        # next). Only a run that has a lock file can be doing that: then the locked check decides.
        if not os.path.lexists(_lock_path(target)):   # lexists: an OSError of its own is "no"
            raise
    with locked_target(target, is_own) as swap:
        check()
        tmp = swap.staging()
        kept, swapped = None, False
        try:
            yield tmp
            kept, swapped = swap.swap(tmp), True
        except OSError as exc:
            raise OutputError(f"cannot write {target}: {exc}") from None
        finally:
            if not swapped and tmp.exists():
                swap.discard(tmp)
    if kept is not None:
        raise OutputError(kept_note.format(target=target, kept=kept))



def check_out_folder(out: Path, marker: str, is_own: OwnCheck, command: str) -> None:
    """Refuse, before any work, an ``--out`` that is a link, a file, or a folder with files that
    ``command`` did not write (its own hold ``marker`` and pass ``is_own``). An empty folder is fine."""
    out = Path(out)
    if out.is_symlink():
        raise OutputError(f"{out} is a symbolic link; pass the folder it points to, or another --out")
    if out.exists():
        if not out.is_dir():
            raise OutputError(f"{out} exists and is not a folder; choose another --out")
        if any(out.iterdir()) and not ((out / marker).is_file() and is_own(out)):
            raise OutputError(f"{out} holds files that {command} did not write; synth never deletes them: "
                              "move them away or choose another --out")
    if out.parent.exists() and not out.parent.is_dir():
        raise OutputError(f"{out.parent} is not a folder; choose another --out")

def probe(path: Path) -> None:
    """Refuse an output path that no file can have (a name too long for the file system, a loop
    of links in its parents) with one line, before the first check's stat raises it."""
    try:
        os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        pass
    except OSError as exc:
        raise OutputError(f"cannot use {path} ({exc.strerror or exc}); choose another --out") from None


def current_umask() -> int:
    """The process's umask (reading it means setting it: set back at once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def replace_file(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` in one step: into a temporary file beside it, then renamed over
    it, so that ``path`` holds the old text or the new, never part of either. The file gets the
    mode an ordinary write would (0666 less the umask): ``tempfile.mkstemp`` makes 0600, which
    would leave a user's spec or report unreadable to the group that reads the rest of the
    output. Raises OSError."""
    path = Path(path)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
        try:
            fd = os.open(tmp, flags, 0o666)      # the kernel takes the umask off
            break
        except FileExistsError:
            continue
    else:
        raise FileExistsError(errno.EEXIST, "no free temporary name", str(path.parent))
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
