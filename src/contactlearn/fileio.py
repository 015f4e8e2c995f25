"""Writing files so that a reader never sees half of one, nor half of a set of them; reading
JSON files so that any problem is one line.

Every file contactlearn writes goes through :func:`atomic_output` (or :func:`write_text_atomic`):
the content is written to a hidden temp file beside the target, then renamed onto it. Inside an
:func:`output_transaction` (the CLI runs every command in one) the renames wait until the whole
block has succeeded: the command's outputs then appear together, or none of them does. A folder
that does not exist yet (``demo -o DIR``) is built as a hidden temp sibling and renamed into place
whole. While the renames run, SIGINT and SIGTERM are held back, so an interrupt comes either
before (nothing written) or after (everything written), and :attr:`Transaction.committed` says
which. Files get the permissions of any other new file (``0o666`` less the umask; an existing
target keeps its mode). Temp files of a process that died (SIGKILL, power loss) are removed the
next time something is written in their folder.
"""

from __future__ import annotations

import contextvars
import errno
import json
import os
import re
import secrets
import shutil
import signal
import stat
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .errors import OutputError

#: What marks a temp file or folder of ours: ``.NAME.cltmp-PID-TOKEN[.SUFFIX]``.
TEMP_MARK = ".cltmp-"
_TEMP_NAME = re.compile(r"^\..+" + re.escape(TEMP_MARK) + r"(\d+)-[0-9a-f]+(\.[^.]*)?$")
#: A temp entry older than this is stale even if its PID is alive again (PIDs are reused).
STALE_AFTER_S = 24 * 3600.0

_current: contextvars.ContextVar[Transaction | None] = contextvars.ContextVar("transaction", default=None)


class Transaction:
    """Outputs staged beside their targets, renamed into place together by :meth:`commit`.

    Use through :func:`output_transaction`; files join it through :func:`atomic_output`.
    """

    def __init__(self) -> None:
        self._staged: dict[Path, Path] = {}  # target -> temp file or folder, in staging order
        self._cleaned: set[Path] = set()
        #: Targets renamed into place so far (all of them once :meth:`commit` returns), relative
        #: to the working folder when inside it.
        self.committed: list[Path] = []

    def stage(self, path: str | os.PathLike[str]) -> Path:
        """The temp path to write ``path``'s content to (same suffix, so formats are inferred)."""
        target = Path(os.path.abspath(path))
        check_output_path(target)
        missing = _topmost_missing_parent(target)
        if missing is None:
            self.discard_one(target)
            self._clean_stale(target.parent)
            temp = _create_unique(target.parent, target.name, target.suffix, folder=False)
            self._staged[target] = temp
            return temp
        if missing not in self._staged:
            self._clean_stale(missing.parent)
            self._staged[missing] = _create_unique(missing.parent, missing.name, "", folder=True)
        inside = self._staged[missing] / target.relative_to(missing)
        inside.parent.mkdir(parents=True, exist_ok=True)
        return inside

    def discard_one(self, target: Path) -> None:
        temp = self._staged.pop(target, None)
        if temp is not None:
            _remove(temp)

    def commit(self) -> list[Path]:
        """Rename every staged output onto its target, with SIGINT/SIGTERM held until done."""
        with _signals_held():
            for target, temp in list(self._staged.items()):
                if target.exists() and not target.is_dir():
                    os.chmod(temp, stat.S_IMODE(target.stat().st_mode))
                try:
                    os.replace(temp, target)
                except OSError as error:
                    self.discard()
                    done = ", ".join(map(str, self.committed)) or "nothing"
                    msg = f"{target}: cannot write ({error.strerror}); written before it: {done}"
                    raise OutputError(msg) from error
                del self._staged[target]
                self.committed.append(_shown(target))
        return self.committed

    def discard(self) -> None:
        """Remove every staged output that was not committed."""
        for target in list(self._staged):
            self.discard_one(target)

    def _clean_stale(self, folder: Path) -> None:
        if folder not in self._cleaned:
            self._cleaned.add(folder)
            remove_stale_temps(folder)


@contextmanager
def output_transaction() -> Iterator[Transaction]:
    """Every file written inside the block appears when the block succeeds, or none does.

    Nested blocks join the outer one.
    """
    outer = _current.get()
    if outer is not None:
        yield outer
        return
    transaction = Transaction()
    token = _current.set(transaction)
    try:
        yield transaction
        transaction.commit()
    finally:
        _current.reset(token)
        transaction.discard()


@contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temp path beside ``path`` (same suffix); it becomes ``path`` if the block succeeds.

    Inside an :func:`output_transaction` the rename waits for the transaction. On any error the
    temp file is removed and ``path`` is left as it was. Bad places to write (an existing folder,
    a parent that is a file, a folder without write permission) raise
    :class:`~contactlearn.errors.OutputError` before anything is written, and so does an
    ``OSError`` raised while the block writes (a full disk).
    """
    with output_transaction() as transaction:
        temp = transaction.stage(path)
        try:
            yield temp
        except OSError as error:  # a full disk, a quota: the write failed, say where
            transaction.discard_one(Path(os.path.abspath(path)))
            msg = f"{path}: cannot write ({error.strerror or error})"
            raise OutputError(msg) from error
        except BaseException:
            transaction.discard_one(Path(os.path.abspath(path)))
            raise


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` through :func:`atomic_output`."""
    with atomic_output(path) as temp:
        temp.write_text(text)


def read_json(path: str | os.PathLike[str], error: type[Exception], *, what: str) -> Any:
    """The JSON value in ``path``; ``error`` with one line naming the file if it can't be had.

    Refused: an unreadable file, bad UTF-8 or JSON, nesting deeper than Python's recursion
    limit, integers of more digits than Python reads. NaN, ``1e400`` (inf) and integers like
    ``10**400`` are left to the field checks, which name the field.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as problem:
        msg = f"{path}: cannot read {what} ({problem.strerror})"
        raise error(msg) from None
    except UnicodeDecodeError as problem:
        msg = f"{path}: not {what} (not UTF-8 text: {problem.reason} at byte {problem.start})"
        raise error(msg) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as problem:
        msg = f"{path}: not {what} ({problem})"
        raise error(msg) from None
    except RecursionError:
        msg = f"{path}: not {what} (nested too deeply)"
        raise error(msg) from None
    except ValueError as problem:  # an integer of more digits than Python reads
        msg = f"{path}: not {what} ({problem})"
        raise error(msg) from None


def check_output_path(path: str | os.PathLike[str], *, flag: str | None = None) -> Path:
    """``path`` if a file can be written there, else :class:`~contactlearn.errors.OutputError`.

    Refused: an existing folder, a parent that is not a folder, a folder without write permission,
    a name the file system cannot hold (too long). Missing parent folders are fine (they are
    created). ``flag`` (e.g. ``"-o"``) prefixes the message.
    """
    path = Path(path)
    where = f"{flag} {path}" if flag else str(path)
    with _cannot_look_at(where):
        _check_writable_place(path, where)
    return path


@contextmanager
def _cannot_look_at(where: str) -> Iterator[None]:
    """OSError (e.g. a name longer than the file system allows) -> a one-line OutputError."""
    try:
        yield
    except OSError as problem:
        msg = f"{where}: cannot write there ({problem.strerror})"
        raise OutputError(msg) from None


def _check_writable_place(path: Path, where: str) -> None:
    if path.is_dir():
        msg = f"{where}: is a folder, expected a file name"
        raise OutputError(msg)
    parent = Path(os.path.abspath(path)).parent
    while not parent.exists() and not parent.is_symlink():
        parent = parent.parent
    if not parent.is_dir():
        msg = f"{where}: {parent} is not a folder"
        raise OutputError(msg)
    if not os.access(parent, os.W_OK | os.X_OK):
        msg = f"{where}: cannot write in {parent} (permission denied)"
        raise OutputError(msg)


def check_output_folder(path: str | os.PathLike[str], *, flag: str | None = None) -> Path:
    """``path`` if it is an existing folder or one that can be created, else ``OutputError``."""
    path = Path(path)
    where = f"{flag} {path}" if flag else str(path)
    with _cannot_look_at(where):
        if path.exists() and not path.is_dir():
            msg = f"{where}: is a file, expected a folder"
            raise OutputError(msg)
    check_output_path(path / "_", flag=flag)
    return path


def remove_stale_temps(folder: str | os.PathLike[str]) -> list[Path]:
    """Remove our temp files and folders in ``folder`` whose process is gone (or that are a day old).

    Returns what was removed.
    """
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        match = _TEMP_NAME.match(entry.name)
        if match is None:
            continue
        try:
            age = now - entry.stat(follow_symlinks=False).st_mtime
        except OSError:
            continue
        pid = int(match.group(1))
        if (pid != os.getpid() and not _process_alive(pid)) or age > STALE_AFTER_S:
            _remove(Path(entry.path))
            removed.append(Path(entry.path))
    return removed


def _shown(path: Path) -> Path:
    relative = os.path.relpath(path)
    return Path(relative) if not relative.startswith("..") else path


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    except (OverflowError, OSError):
        return False
    return True


def _topmost_missing_parent(target: Path) -> Path | None:
    missing = None
    parent = target.parent
    while not parent.exists():
        missing, parent = parent, parent.parent
    return missing


def _create_unique(where: Path, name: str, suffix: str, *, folder: bool) -> Path:
    for _ in range(100):
        temp = where / f".{name}{TEMP_MARK}{os.getpid()}-{secrets.token_hex(4)}{suffix}"
        try:
            if folder:
                os.mkdir(temp, 0o777)  # the umask applies, as to any new folder
            else:
                os.close(os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        except OSError as error:
            msg = f"{where / name}: cannot write ({error.strerror})"
            raise OutputError(msg) from error
        return temp
    msg = f"{where / name}: cannot create a temp file beside it"
    raise OutputError(msg)


def _remove(path: Path) -> None:
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    except FileNotFoundError:
        pass
    except OSError as error:
        if error.errno not in (errno.ENOENT, errno.ENOTDIR):
            raise


@contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM during the block, then deliver the first that came."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    held = (signal.SIGINT, signal.SIGTERM)
    previous = {sig: signal.signal(sig, lambda sig, _frame: caught.append(sig)) for sig in held}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if caught:
            signal.raise_signal(caught[0])
