"""Atomic file output: a temporary file in the target's directory, flushed, then renamed.

A reader (or an interrupted run) sees either the previous file or the complete new one, never a
half-written file: the data go to a temporary file beside the target, are flushed to the disk,
and :func:`os.replace` swaps it in (a rename within one directory is atomic on POSIX).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from robustrel.errors import ModelError

__all__ = ["atomic_open", "atomic_save", "atomic_write_text", "check_output_path"]


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on a clean exit it replaces ``path``.

    On an exception (``KeyboardInterrupt`` included) the temporary file is removed and
    ``path`` is left as it was.

    Parameters
    ----------
    path : str or Path
        The file to write.
    mode : str
        ``"w"`` for text, ``"wb"`` for bytes.
    """
    path = Path(path)
    fh = tempfile.NamedTemporaryFile(mode, dir=path.parent, prefix=f".{path.name}.",
                                     suffix=".tmp", delete=False)
    try:
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(fh.name, 0o666 & ~_umask())
        os.replace(fh.name, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(fh.name)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_open`).

    Parameters
    ----------
    path : str or Path
        The file.
    text : str
        Its whole content.
    """
    with atomic_open(path, "w") as fh:
        fh.write(text)


def atomic_save(path: str | Path, save: Callable[[IO[bytes]], None]) -> None:
    """Let ``save`` write bytes into a temporary file that then replaces ``path``.

    Parameters
    ----------
    path : str or Path
        The file.
    save : callable
        Called with the open binary file (e.g. ``lambda fh: fig.savefig(fh, format="png")``).
    """
    with atomic_open(path, "wb") as fh:
        save(fh)


def _probe(folder: Path) -> None:
    """Create and remove a file in ``folder`` (os.access alone trusts root and some mounts)."""
    with tempfile.NamedTemporaryFile(dir=folder, prefix=".robustrel-probe-"):
        pass


def check_output_path(path: str | Path, option: str, *, directory: bool = False) -> None:
    """Check, before any computing, that ``path`` can be written.

    Parameters
    ----------
    path : str or Path
        The output file (or, with ``directory=True``, the output folder, created if missing).
    option : str
        The option that named it, for the message (e.g. ``"--json"``).
    directory : bool
        Whether ``path`` is a folder to write files into.

    Raises
    ------
    ModelError
        If the path is a folder where a file is wanted (or the reverse), its folder does not
        exist, or the folder is not writable.
    """
    path = Path(path)
    if directory and path.exists() and not path.is_dir():
        raise ModelError(f"{option} {path}: not a directory; give a folder for the files")
    if not directory and path.is_dir():
        raise ModelError(f"{option} {path}: is a directory; give a file name, e.g. "
                         f"{path / 'out'}")
    folder = path if directory and path.is_dir() else path.parent
    if not folder.is_dir():
        raise ModelError(f"{option} {path}: directory {folder} does not exist; create it "
                         "first or choose another path")
    try:
        if not os.access(folder, os.W_OK | os.X_OK):
            raise PermissionError(f"no write permission on {folder}")
        _probe(folder)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise ModelError(f"{option} {path}: directory {folder} is not writable ({reason}); "
                         "choose another path") from None
