"""Writing outputs so that a failed run leaves no half-written file behind.

Single files go to a temporary file beside the target, renamed over it at the end; a set of
outputs goes to a temporary folder beside the output folder, whose entries are moved in at the
end (a folder entry, such as ``slicer/``, replaces the old folder of that name as a whole).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path


def write_atomically(target: Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(temporary)`` and rename the temporary file (in a fresh folder beside
    ``target``, same name) over ``target``; on any error the temporary file is removed and
    ``target`` is untouched. The writer creates the file, so it gets the usual permissions."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        temporary = staging / target.name
        write(temporary)
        os.replace(temporary, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return target


@contextmanager
def staged_directory(target: Path) -> Iterator[Path]:
    """Yield a fresh temporary folder beside ``target``; when the block ends without an error,
    move its entries into ``target`` (created if missing), replacing entries of the same name.
    On an error the temporary folder is removed and ``target`` is left as it was."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        yield staging
        target.mkdir(exist_ok=True)
        for entry in sorted(staging.iterdir()):
            _move_in(entry, target / entry.name, staging)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _move_in(source: Path, destination: Path, staging: Path) -> None:
    if destination.is_dir() and not destination.is_symlink():
        retired = staging / f".old-{destination.name}"
        os.replace(destination, retired)
    os.replace(source, destination)
