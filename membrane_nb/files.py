"""Output files: one atomic writer for every output, and the checks made before a run.

Every file the package writes (run datasets, sweep point files, ``sweep.nc``,
check-points, figures) goes through :func:`atomic_write`: the content is
written to a hidden temporary file in the target folder, given the mode the
user's umask asks for (0644 under umask 022, as any other tool's output), and
renamed over the target only when it is complete. An exception or a signal
during the write removes the temporary file, so a file that exists is whole
and a failed write leaves nothing behind.

:func:`check_output_file` and :func:`check_output_folder` refuse, before
anything runs, the outputs that would destroy an input or could not be
written.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import stat
import sys
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

# the C libraries (netCDF, HDF5) report a failed write as RuntimeError: these are what they say
_C_WRITE_ERRORS = ("NetCDF", "HDF")


class WriteError(OSError):
    """An output could not be written; nothing partial was left behind."""


class OutputPathError(ValueError):
    """An output path that cannot be used: empty, not valid UTF-8, or naming a folder where a file is meant."""


class OutputBusyError(FileExistsError):
    """Another process is writing the same output (it holds :func:`claim_output` on it)."""


class NotRegularFileError(FileExistsError):
    """An output path that names something the package never replaces: a symlink, device, FIFO or socket."""


# the signals the package turns into interruptions (cli), holds while blocks of kernel work run
# (threads) and answers with a check-point (checkpoint.Periodic)
SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))

# Signals that arrive while a file is written are held until the write ends: an exception raised
# inside the netCDF library's write (which holds xarray's lock) would leave that lock taken and the
# process hung in the clean-up. The command line's handlers call `interrupt_or_defer`.
_writing = 0
_pending: list[BaseException] = []
# every file atomic_write put in place in this process, in order (recorded while signals are held,
# so a caller can tell whether an interruption came before or after its output was complete)
_completed: list[Path] = []


def completed_writes() -> int:
    """How many files :func:`atomic_write` has put in place in this process so far (a mark)."""
    return len(_completed)


def completed_since(mark: int, path: str | Path) -> bool:
    """True when :func:`atomic_write` put ``path`` in place after ``mark`` (see :func:`completed_writes`)."""
    return any(same_file(p, path) for p in _completed[mark:])


def note_on(exc: BaseException, name: str, text: str) -> None:
    """Put ``text`` on an exception on its way out, as its attribute ``name``.

    The command line reads these to say what an interruption or failure kept: ``written`` (an output
    complete and in place before it), ``kept_note`` (a check-point written for it) and ``sweep_note``
    (the points of a sweep kept).
    """
    setattr(exc, name, text)


def interrupt_or_defer(exc: BaseException) -> None:
    """Raise ``exc`` now, or, during :func:`atomic_write`'s write, when the write ends."""
    if _writing:
        if not _pending:
            _pending.append(exc)
        return
    raise exc


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    global _writing
    _writing += 1
    try:
        yield
    finally:
        _writing -= 1
    _raise_pending()


def raise_held() -> None:
    """Inside :func:`atomic_write`'s block, raise an interruption held so far, now.

    For writers that call the netCDF library many times (a streaming combine): between two calls
    no library lock is held, so an interruption can take effect there instead of at the end.
    """
    if _pending:
        exc = _pending.pop()
        _pending.clear()
        raise exc


def _raise_pending() -> None:
    """Raise the interruption held during the write, once no write is in progress."""
    if not _writing and _pending:
        exc = _pending.pop()
        _pending.clear()
        raise exc


def current_umask() -> int:
    """The process's umask, read without changing it where the system allows (Linux)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # elsewhere: read it by setting it, and put it back at once
    os.umask(mask)
    return mask


def partial_prefix(path: Path) -> str:
    """Prefix of the temporary files of ``path``: ``.NAME.`` (they end in ``.part``)."""
    return f".{path.name}."


_KINDS = (
    (stat.S_ISLNK, "a symbolic link"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
)


def refuse_non_regular(path: str | Path, what: str = "output") -> None:
    """Raise unless ``path`` is absent or a regular file: the only thing an output may replace.

    A symbolic link is refused, not followed (a write would replace the link by a file and
    leave its target as it was): give the target's own path instead. Folders are refused by
    the callers with their own message.

    Raises
    ------
    NotRegularFileError
        ``path`` is a symbolic link, a device, a FIFO or a socket.
    """
    try:
        mode = os.lstat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return
    except OSError:
        return  # unreadable: the write itself will say why
    for test, kind in _KINDS:
        if test(mode):
            if kind == "a symbolic link":
                target = os.readlink(path)
                raise NotRegularFileError(
                    f"{what} {path}: is a symbolic link (to {target}); outputs never replace or follow links, "
                    "give the file's own path or another name"
                )
            raise NotRegularFileError(
                f"{what} {path}: is {kind}, not a regular file; an output replaces only a regular file (with "
                "--force), give another name"
            )


@contextlib.contextmanager
def atomic_write(path: str | Path, keep_suffix: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` when the block succeeds.

    The temporary file is ``.NAME.XXXXXXXX.part`` in the target's folder (same
    file system, so the rename is atomic). It gets mode ``0o666 & ~umask``. On
    any exception, ``KeyboardInterrupt`` and the package's signal exits
    included, it is removed and the exception goes on. An interruption that
    the command line's signal handlers raise during the block is held until
    the block ends (then the file is removed, not renamed); one raised during
    the rename is held until the rename is done, and carries the attribute
    ``written`` (the complete file's path). ``path`` must be absent or a regular file
    (:func:`refuse_non_regular`), checked before the write and again before the rename. A ``RuntimeError`` of
    the netCDF or HDF5 library (what a full disk raises there) becomes a
    :class:`WriteError`.

    Parameters
    ----------
    path : str or Path
        The file to create or replace.
    keep_suffix : bool
        End the temporary name in ``.part`` plus the target's suffix (``.part.gif``), for
        writers that choose the format by the file name.
    """
    path = Path(path)
    refuse_non_regular(path)
    folder = path.parent
    suffix = ".part" + (path.suffix if keep_suffix else "")
    try:
        fd, name = tempfile.mkstemp(prefix=partial_prefix(path), suffix=suffix, dir=folder)
    except OSError as exc:  # the hidden temporary name means nothing to the user: name the output
        raise WriteError(exc.errno, f"cannot create a file in folder {folder} ({exc.strerror})", str(path)) from None
    os.close(fd)
    tmp = Path(name)
    renamed = False
    try:
        os.chmod(tmp, 0o666 & ~current_umask())
        with _signals_held():  # a signal here takes effect when the write ends, before the rename
            yield tmp
        # one held during the rename is raised after it: the file is then whole, and the exception says so
        global _writing
        _writing += 1
        try:
            refuse_non_regular(path)  # again: something may have been put there while the file was written
            os.replace(tmp, path)
            renamed = True
            _completed.append(path)
        finally:
            _writing -= 1
        _raise_pending()
    except RuntimeError as exc:
        tmp.unlink(missing_ok=True)
        if any(s in str(exc) for s in _C_WRITE_ERRORS):
            raise WriteError(errno.EIO, f"{exc} (is the disk full?)", str(path)) from None
        raise
    except BaseException as exc:
        if renamed:
            note_on(exc, "written", str(path))
        else:
            tmp.unlink(missing_ok=True)
        raise


def same_file(a: str | Path, b: str | Path) -> bool:
    """True when ``a`` and ``b`` name one file (symlinks, ``..`` and hard links included)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        try:
            return Path(a).resolve() == Path(b).resolve()
        except OSError:
            return False


def _refuse_inputs(path: Path, inputs: Iterable[str | Path], what: str) -> None:
    for src in inputs:
        if src is not None and Path(src).exists() and same_file(path, src):
            raise FileExistsError(f"{what} {path}: is the input file {src}; give another output name")


def _utf8(text: str, what: str) -> None:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise OutputPathError(f"{what} {text!a}: the name is not valid UTF-8; give another name") from None


def _writable_folder(folder: Path, what: str, path: Path) -> None:
    if not folder.is_dir():
        raise FileNotFoundError(f"{what} {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise PermissionError(f"{what} {path}: folder {folder} is not writable")


def check_output_file(
    path: str | Path,
    *,
    force: bool = False,
    inputs: Iterable[str | Path] = (),
    what: str = "output",
    example: str = "run.nc",
) -> Path:
    """Check, before a run, that ``path`` can be written as a file.

    Raises
    ------
    FileExistsError
        ``path`` is one of ``inputs`` (whatever ``force`` says), or exists and
        ``force`` is false.
    NotRegularFileError
        ``path`` is a symbolic link, device, FIFO or socket (whatever ``force`` says).
    OutputPathError
        ``path`` is empty, not valid UTF-8 or ends with a separator.
    IsADirectoryError
        ``path`` names a folder.
    FileNotFoundError, PermissionError
        Its folder is missing or not writable.
    """
    text = str(path)
    if not text:
        raise OutputPathError(f"{what}: empty path; give a file name such as {example}")
    _utf8(text, what)
    if text.endswith(("/", os.sep)):
        raise OutputPathError(f"{what} {text}: names a folder; give a file name such as {text}{example}")
    path = Path(text)
    _refuse_inputs(path, inputs, what)
    refuse_non_regular(path, what)
    if path.is_dir():
        raise IsADirectoryError(f"{what} {path}: is a folder; give a file name such as {path / example}")
    if path.exists() and not force:
        raise FileExistsError(f"{what} {path}: exists; pass --force to overwrite it")
    _writable_folder(path.parent, what, path)
    return path


def check_output_folder(path: str | Path, *, inputs: Iterable[str | Path] = (), what: str = "output") -> Path:
    """Check, before a run, that ``path`` is or can become a writable folder (it is not created here).

    Raises
    ------
    FileExistsError
        ``path`` is one of ``inputs`` or an existing file that is not a folder.
    OutputPathError
        ``path`` is empty or not valid UTF-8.
    FileNotFoundError, PermissionError
        Neither it nor its nearest existing parent is a writable folder.
    """
    text = str(path)
    if not text:
        raise OutputPathError(f"{what}: empty path; give a folder name")
    _utf8(text, what)
    path = Path(text)
    _refuse_inputs(path, inputs, what)
    if path.exists():
        if not path.is_dir():
            raise FileExistsError(f"{what} {path}: exists and is not a folder; give a folder name")
        _writable_folder(path, what, path)
        return path
    parent = path.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise FileExistsError(f"{what} {path}: {parent} is not a folder")
    _writable_folder(parent, what, path)
    return path


@contextlib.contextmanager
def file_lock(path: str | Path, *, blocking: bool = True) -> Iterator[bool]:
    """Hold an exclusive ``flock`` on ``path`` (created if missing) while the block runs.

    Yields True when the lock is held, False when ``blocking`` is false and
    another process holds it. The lock goes with the process: a process that
    is killed releases it. The lock file itself is left in place (removing it
    would race with a process waiting on it).
    """
    import fcntl

    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def lock_path(path: str | Path) -> Path:
    """The lock file of the output ``path``: ``.NAME.lock`` beside it (see :func:`claim_output`).

    For an output folder whose parents are still to be created (``figures -o a/b/figs``), the
    lock file is in the nearest folder that exists, named after the rest of the path
    (``.b%figs.lock`` in ``a``).
    """
    path = Path(path).absolute()
    parent, rest = path.parent, [path.name]
    while not parent.is_dir() and parent != parent.parent:
        rest.insert(0, parent.name)
        parent = parent.parent
    return parent / f".{'%'.join(rest)}.lock"


def _holder(fd: int) -> str:
    """What the lock file open as ``fd`` says of the process that holds it."""
    try:
        text = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
    except OSError:
        text = ""
    pid, _, command = text.partition(" ")
    if not pid.isdigit():
        return "another process"
    return f"process {pid}" + (f" ({command[:80]})" if command else "")


@contextlib.contextmanager
def claim_output(path: str | Path, what: str = "-o", lock: str | Path | None = None) -> Iterator[Path]:
    """Hold the output ``path`` for this process while the block runs, or refuse at once.

    An exclusive, non-blocking ``flock`` on :func:`lock_path` (created in the output's folder,
    which must exist) is taken before anything is computed and kept until after the output
    has been renamed into place, so that a second run into the same output, with ``--force``
    or without, is refused at once instead of computing everything and then losing its result
    or the first one's. Temporary files of ``path`` that a killed write left are removed when the
    claim is taken and when it ends. The lock file holds the holder's process id and command; it is removed
    by its holder at the end (a killed holder leaves it, harmless: the lock went with the
    process, and the next claim takes and removes it).

    The lock file is opened without following a symbolic link and must be a regular file: a
    link, FIFO, device or folder planted at its name is refused, never written through or removed.
    ``lock`` names another lock file than :func:`lock_path` (``figures`` locks a file inside its
    output folder).

    Raises
    ------
    OutputBusyError
        Another process holds the claim; the message names it.
    OutputPathError
        No file can be created in the output's folder, or something that is not a regular file
        is at the lock file's name.
    """
    import fcntl

    path = Path(path)
    lock = lock_path(path) if lock is None else Path(lock)
    flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    while True:
        try:
            fd = os.open(lock, flags, 0o666 & ~current_umask())
        except OSError as exc:
            if exc.errno in (errno.ELOOP, errno.EISDIR, errno.ENXIO):
                raise OutputPathError(
                    f"{what} {path}: its lock file {lock} is not a regular file; remove it and run again"
                ) from None
            if os.path.lexists(lock):  # left by another user's run, say
                raise OutputPathError(
                    f"{what} {path}: cannot open its lock file {lock} ({exc.strerror or exc}); remove it if no "
                    "run is writing this output"
                ) from None
            raise OutputPathError(
                f"{what} {path}: cannot create files in folder {lock.parent} ({exc.strerror or exc})"
            ) from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise OutputPathError(f"{what} {path}: its lock file {lock} is not a regular file; remove it and run again")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise OutputBusyError(
                f"{what} {path}: {holder} is writing it; wait for it to end or give another name"
            ) from None
        try:  # the holder before us may have removed the file after we opened it: take the one in place
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        command = " ".join(os.path.basename(a) if i == 0 else a for i, a in enumerate(sys.argv[:3]))
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {_printable(command)}\n".encode("utf-8", "replace"), 0)
        remove_stale_partials(path)  # no other process writes this output now: what is there was left by a kill
        yield path
        remove_stale_partials(path)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)  # closing releases the lock, after the unlink: a waiter then sees the name gone


def stale_partials(path: str | Path) -> list[Path]:
    """The temporary files :func:`atomic_write` makes for ``path`` (``.NAME.XXXXXXXX.part[.suffix]``).

    Only the names of ``path`` itself: not those of ``NAME.checkpoint`` or of another file whose
    name starts with NAME.
    """
    import re

    path = Path(path)
    pattern = re.compile(rf"{re.escape(partial_prefix(path))}[A-Za-z0-9_]{{8}}\.part(\.[^.]+)?")
    try:
        names = os.listdir(path.parent if str(path.parent) else ".")
    except OSError:
        return []
    return sorted(path.parent / n for n in names if pattern.fullmatch(n))


def remove_stale_partials(path: str | Path) -> None:
    """Remove the temporary files of ``path`` left by a killed write; call only while holding its claim."""
    for tmp in stale_partials(path):
        with contextlib.suppress(OSError):
            tmp.unlink()


def _printable(text: str) -> str:
    return "".join(c if c.isprintable() else "?" for c in text)
