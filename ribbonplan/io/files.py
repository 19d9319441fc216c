"""Writing outputs so that a failed, killed or concurrent run never loses or mixes results.

Single files go to a temporary file beside the target, renamed over it at the end
(:func:`write_atomically`); a set of outputs goes to a temporary folder whose entries are moved
into the output folder at the end (:func:`staged_directory`; a folder entry, such as
``slicer/``, replaces the old folder of that name as a whole). The temporary folder is made
inside the output folder when that exists (so a mount point works: the moves never cross a
filesystem), else beside it. Its name, ``.<name>.staging-<pid>-<random>``, carries the
writer's process id: a run killed with ``kill -9`` leaves it behind, and the next run into the
same place removes it once that process is gone. The entries are moved in under an exclusive
lock on the output folder, so two runs writing the same folder leave the complete result of
one of them, never a mixture.

:func:`check_output_path` is every command's check of an output path before any work: not one
of its inputs, no input inside a folder entry it replaces (``ct/``, ``slicer/``), a file where
a file is wanted and a folder where a folder is, in a writable place. Any :class:`OSError`
while writing becomes one :class:`~ribbonplan.errors.OutputError` naming the path.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from ribbonplan.errors import OutputError

_STAGING = ".staging-"
#: Test hook: when this environment variable names a file, a writer creates that file once
#: its outputs are staged and then waits :data:`PAUSE_SECONDS` before moving them in, so that
#: a test can kill it exactly there (``tests/test_faults.py``).
PAUSE_BEFORE_COMMIT = "RIBBONPLAN_TEST_PAUSE_BEFORE_COMMIT"
#: How long the test hook waits (s).
PAUSE_SECONDS = 120.0


def file_stem(name: str) -> str:
    """A file name's stem made of ``name`` (a scenario's, a ribbon's): its characters other
    than ASCII letters, digits, ``.``, ``_`` and ``-`` become ``_``, and so does a leading
    ``.``, so that it stays in its folder (no ``/``, no ``..``) and is not hidden."""
    return re.sub(r"^\.", "_", re.sub(r"[^A-Za-z0-9._-]", "_", name))


def write_atomically(target: Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(temporary)`` and rename the temporary file (in a fresh folder beside
    ``target``, same name) over ``target``; on any error the temporary file is removed and
    ``target`` is untouched. The writer creates the file, so it gets the usual permissions.

    Raises:
        OutputError: ``target`` is a folder, or its folder cannot be made or written.
    """
    target = Path(target)
    if target.is_dir():
        raise OutputError(str(target), "is a folder; give the path of a file to write")
    with _staging(target.parent, target.name, str(target)) as staging:
        temporary = staging / target.name
        write(temporary)
        _pause_if_asked()
        os.replace(temporary, target)
    return target


@contextmanager
def staged_directory(target: Path, owned: Iterable[str] = ()) -> Iterator[Path]:
    """Yield a fresh temporary folder (inside ``target`` when it exists, else beside it);
    when the block ends without an error, move its entries into ``target`` (created if
    missing) under an exclusive lock on ``target``, replacing entries of the same name, and
    remove the entries named in ``owned`` (those the output may write, a trailing ``/`` for a
    folder) that this run did not write, so that the folder never mixes two runs (an earlier
    ``rtdose.dcm`` beside a new plan). On an error the temporary folder is removed and
    ``target`` is left as it was.

    Raises:
        OutputError: ``target`` is a file; an entry would replace a folder by a file or a file
            by a folder (nothing is moved in); or a folder cannot be made or written.
    """
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise OutputError(str(target), "is a file, not a folder")
    inside = target.is_dir()
    where, name = (target, "") if inside else (target.parent, target.name)
    if inside:
        remove_stale_staging(target.parent, target.name)  # of runs before target existed
    with _staging(where, name, str(target)) as staging:
        yield staging
        _pause_if_asked()
        target.mkdir(exist_ok=True)
        with _locked(target):
            entries = sorted(staging.iterdir())
            for entry in entries:
                _check_kind(target / entry.name, entry.is_dir(), str(target))
            for entry in entries:
                _move_in(entry, target / entry.name, staging)
            written = {entry.name for entry in entries}
            for name in {name.rstrip("/") for name in owned} - written:
                _remove(target / name, staging)


def check_output_path(
    target: str | Path,
    field: str,
    *,
    folder: bool = False,
    inputs: Iterable[str | Path] = (),
    writes: Iterable[str] = (),
) -> Path:
    """Check an output path before any work is done; the path.

    Args:
        target: the file (or, with ``folder``, the folder) to write.
        field: the parameter that named it (the command line: its option), e.g. ``out``, for
            the message.
        folder: ``target`` is a folder of outputs (``export``, ``dose``...), else one file.
        inputs: every file the command reads (scenario, its meshes, plan, dwell file...):
            none may be written over, nor lie inside a folder entry the output replaces.
        writes: for a folder, the names of the entries it will write into it (a trailing
            ``/`` for a folder entry, which replaces the old folder of that name as a whole).

    Raises:
        OutputError: naming ``field`` when the target (or an entry it will write) is one of
            the inputs or a folder it replaces holds one, is a folder where a file is wanted
            or a file where a folder is, or lies in a place that cannot be written or checked
            (a name too long for the file system).
    """
    try:
        return _check_output(Path(target), field, folder, inputs, list(writes))
    except OSError as error:
        raise OutputError(field, f"cannot be checked: {error.strerror or error}") from None


def _check_output(
    target: Path, field: str, folder: bool, inputs: Iterable[str | Path], writes: list[str]
) -> Path:
    """:func:`check_output_path`'s checks (an OSError raised as it is)."""
    names = writes if folder else []
    written = [target / name.rstrip("/") for name in names] if folder else [target]
    replaced = [target / name.rstrip("/") for name in names if name.endswith("/")]
    for source in inputs:
        _check_kept(Path(source), written, replaced, field)
    if folder and target.exists() and not target.is_dir():
        raise OutputError(field, f"{str(target)!r} is a file, not a folder")
    if not folder and target.is_dir():
        raise OutputError(field, f"{str(target)!r} is a folder; give the path of a file")
    for name in names:
        _check_kind(target / name.rstrip("/"), name.endswith("/"), field)
    existing = _nearest_existing(target if folder else target.parent)
    if not existing.is_dir():
        raise OutputError(field, f"{str(existing)!r} is a file, so nothing can be written under it")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputError(field, f"cannot write in {str(existing)!r}: permission denied")
    return target


def remove_stale_staging(where: Path, name: str) -> None:
    """Remove the staging folders ``.<name>.staging-<pid>-*`` in ``where`` left by writers
    that are no longer running (killed before they could clean up)."""
    prefix = f".{name}{_STAGING}"
    try:
        entries = list(Path(where).iterdir())
    except OSError:
        return
    for entry in entries:
        pid = entry.name[len(prefix) :].split("-", 1)[0]
        if entry.name.startswith(prefix) and pid.isdigit() and not _running(int(pid)):
            shutil.rmtree(entry, ignore_errors=True)


def _os_reason(error: OSError, where: Path | str) -> str:
    """The operating system's words for ``error`` and the path, ``No space left on device
    (DIR/ct/ct_0001.dcm)``: those of the first error in its chain of causes that has them (a
    library may wrap the error, pydicom with its whole traceback in the message), else the
    first line of its message; the path is ``where`` when the error names none."""
    cause: BaseException | None = error
    while cause is not None:
        if isinstance(cause, OSError) and cause.strerror:
            return f"{cause.strerror} ({cause.filename or error.filename or where})"
        cause = cause.__cause__
    text = str(error).strip().splitlines()
    return f"{text[0] if text else type(error).__name__} ({error.filename or where})"


@contextmanager
def _staging(where: Path, name: str, shown: str) -> Iterator[Path]:
    """A fresh staging folder in ``where`` (made if missing), removed at the end; every
    :class:`OSError` inside becomes an :class:`OutputError` naming ``shown``."""
    staging = None
    try:
        where.mkdir(parents=True, exist_ok=True)
        remove_stale_staging(where, name)
        prefix = f".{name}{_STAGING}{os.getpid()}-"
        staging = Path(tempfile.mkdtemp(prefix=prefix, dir=where))
        yield staging
    except OSError as error:
        raise OutputError(shown, f"cannot write: {_os_reason(error, where)}") from None
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)


@contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """An exclusive ``flock`` on ``folder`` for the block (none where flock is missing)."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    handle = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX)
        yield
    finally:
        os.close(handle)  # releases the lock


def _check_kind(destination: Path, want_folder: bool, field: str) -> None:
    """Refuse to replace a folder by a file or a file by a folder."""
    if not (destination.exists() or destination.is_symlink()):
        return
    was_folder = destination.is_dir() and not destination.is_symlink()
    if want_folder != was_folder:
        old, new = ("folder", "file") if was_folder else ("file", "folder")
        raise OutputError(
            field,
            f"{str(destination)!r} is a {old} where this command writes a {new}; move it away "
            "(nothing was written)",
        )


def _pause_if_asked() -> None:
    """The test hook of :data:`PAUSE_BEFORE_COMMIT`."""
    marker = os.environ.get(PAUSE_BEFORE_COMMIT)
    if marker:
        Path(marker).touch()
        time.sleep(PAUSE_SECONDS)


def _move_in(source: Path, destination: Path, staging: Path) -> None:
    _retire_folder(destination, staging)
    os.replace(source, destination)


def _remove(path: Path, staging: Path) -> None:
    """Remove an earlier run's entry ``path``."""
    if not _retire_folder(path, staging) and (path.exists() or path.is_symlink()):
        path.unlink()


def _retire_folder(path: Path, staging: Path) -> bool:
    """Move ``path``, when it is a folder (not a symlink to one), into ``staging``, which is
    removed with it; whether it was one."""
    if not path.is_dir() or path.is_symlink():
        return False
    os.replace(path, staging / f".old-{path.name}")
    return True


def _check_kept(source: Path, written: list[Path], replaced: list[Path], field: str) -> None:
    """Refuse outputs that would write over the input ``source`` (one of ``written`` is it)
    or remove it (it lies inside one of the ``replaced`` folders)."""
    for path in written:
        if _same(path, source):
            raise OutputError(
                field, f"{str(path)!r} is an input of this command ({source}); write elsewhere"
            )
    for folder in replaced:
        if _inside(source, folder):
            raise OutputError(
                field,
                f"{str(folder)!r}, a folder this command replaces as a whole, holds an input of "
                f"this command ({source}); move the input out of it or write elsewhere",
            )


def _inside(path: Path, folder: Path) -> bool:
    """Whether ``path`` lies in ``folder`` at any depth: by the names given, or once symlinks
    are followed (of the folders on the way, or of the path itself)."""
    places = {
        Path(os.path.abspath(path)),
        Path(os.path.realpath(path.parent)) / path.name,
        Path(os.path.realpath(path)),
    }
    folders = {Path(os.path.abspath(folder)), Path(os.path.realpath(folder))}
    return any(place.is_relative_to(where) for place in places for where in folders)


def _same(first: Path, second: Path) -> bool:
    """Whether two paths name the same file (hard links and symlinks included)."""
    try:
        return os.path.samefile(first, second)
    except OSError:
        return os.path.realpath(first) == os.path.realpath(second)


def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists."""
    path = Path(os.path.abspath(path or "."))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _running(pid: int) -> bool:
    """Whether a process ``pid`` exists (ours or another user's)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True
