"""Output files: written atomically, through symbolic links, never over an input, and named
so that two studies never share a name.

The rules every file robustrel writes follows:

- **Atomic.** The data go to a temporary file beside the target, are flushed to the disk, and
  :func:`os.replace` swaps it in (a rename within one directory is atomic on POSIX): a reader,
  or an interrupted run, sees the previous file or the complete new one, never half of one.
- **Through a symbolic link to its target.** A link is followed (to the end of a chain) and
  its target is replaced, atomically, the link left as it is; the temporary file goes beside
  the target, so the rename stays within one directory.
- **The existing file's mode kept.** A file of mode 0600 stays 0600; a new one gets 0666 less
  the umask, as :func:`open` would give it.
- **Never over an input.** :func:`check_not_input` refuses an output that is an input of the
  same command (its problem file), by any path to it (a link, a hard link, ``./``), and
  :func:`check_distinct` two outputs that are one file.
- **Unique names.** :func:`output_name` names a study's page after its title; a title the
  name cannot keep whole (another character than ASCII letters, digits, ``_``, ``.`` and
  single inner ``-``, or too long) gets a short hash of the whole title, so that two titles
  differing only in, say, an accented letter name two files.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import stat
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from robustrel.errors import ModelError

__all__ = ["atomic_open", "atomic_replace", "atomic_save", "atomic_write_text",
           "check_distinct", "check_name_length", "check_not_input", "check_output_path",
           "output_name", "write_target"]

#: Longest file name, in bytes, where the file system does not say (most say 255).
NAME_MAX = 255
#: Bytes of a title's slug kept in a hashed name.
HASHED_STEM_BYTES = 120

_WORD = r"[A-Za-z0-9_]+(?:\.[A-Za-z0-9_]+)*"
_PART = rf"{_WORD}(?:-{_WORD})*"
#: Titles whose slug is their name unchanged: a command's page of a study with a plain name
#: (``run amd-building``, ``compare spencer1994-sdof``, ``reproduce spencer1994-sdof (sorm)``).
_PLAIN_TITLE = re.compile(rf"(?:run|compare) {_PART}|reproduce {_PART} \({_PART}\)")


def write_target(path: str | Path) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or the end of its chain of
    symbolic links (made absolute).

    Parameters
    ----------
    path : str or Path
        The file named by the user.
    """
    return Path(os.path.realpath(path))


def _mode_for(target: Path) -> int:
    """The mode the new file gets: the existing file's, or 0666 less the umask."""
    try:
        return stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        return 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``'s target; on a clean exit it replaces the target.

    On an exception (``KeyboardInterrupt`` included) the temporary file is removed and
    ``path`` is left as it was.  A symbolic link is written through (its target replaced, the
    link kept), and an existing file keeps its mode.

    Parameters
    ----------
    path : str or Path
        The file to write.
    mode : str
        ``"w"`` for text (UTF-8), ``"wb"`` for bytes.
    """
    target = write_target(path)
    fh = tempfile.NamedTemporaryFile(mode, dir=target.parent, prefix=f".{target.name}.",
                                     suffix=".tmp", delete=False,
                                     **({} if "b" in mode else {"encoding": "utf-8"}))
    try:
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(fh.name, _mode_for(target))
        os.replace(fh.name, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(fh.name)
        raise


def atomic_replace(source: str | Path, path: str | Path) -> Path:
    """Move the finished file ``source`` onto ``path`` (through a symbolic link to its target,
    keeping an existing file's mode) in one rename; returns ``path``.

    Parameters
    ----------
    source : str or Path
        A complete file on the same file system (e.g. in a temporary folder beside ``path``).
    path : str or Path
        The file it becomes.
    """
    target = write_target(path)
    os.chmod(source, _mode_for(target))
    os.replace(source, target)
    return Path(path)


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


def _slug(title: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.]+", "-", title).strip("-.")


def output_name(title: str, suffix: str = ".html") -> str:
    """The file name of a study's page: its title's slug, unique to the title.

    A plain title (``run NAME``, ``compare NAME``, ``reproduce NAME (BACKEND)``, each name of
    ASCII letters, digits, ``_``, inner ``.`` and single inner ``-``) keeps its slug as the name
    (``run amd-building`` -> ``run-amd-building.html``): no other plain title has it.  Any
    other title (a space or another character in the name, a letter outside ASCII, control
    characters) or a name longer than the file system takes gets its slug, cut to
    :data:`HASHED_STEM_BYTES`, then ``--`` and ten hex digits of the title's SHA-256
    (``run Étude`` -> ``run-tude--<hash>.html``): a plain slug never holds ``--``, so the two
    kinds never meet, and titles differing anywhere name different files.

    Parameters
    ----------
    title : str
        The study's title, e.g. ``"run amd-building"``.
    suffix : str
        The file's extension, with its dot.
    """
    slug = _slug(title)
    name = slug + suffix
    if _PLAIN_TITLE.fullmatch(title) and len(name.encode()) <= NAME_MAX:
        return name
    digest = hashlib.sha256(title.encode("utf-8", "surrogatepass")).hexdigest()[:10]
    stem = slug[:HASHED_STEM_BYTES].rstrip("-.") or "page"
    return f"{stem}--{digest}{suffix}"


def _probe(folder: Path) -> None:
    """Create and remove a file in ``folder`` (os.access alone trusts root and some mounts)."""
    with tempfile.NamedTemporaryFile(dir=folder, prefix=".robustrel-probe-"):
        pass


def check_output_path(path: str | Path, option: str, *, directory: bool = False) -> None:
    """Check, before any computing, that ``path`` can be written.

    A symbolic link is checked as what a write goes to: its target (a file) or the folder it
    points to.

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
        exist, the folder is not writable, or its name is too long for the file system.
    """
    path = Path(path)
    target = write_target(path)
    if directory and target.exists() and not target.is_dir():
        raise ModelError(f"{option} {path}: not a directory; give a folder for the files")
    if not directory and target.is_dir():
        raise ModelError(f"{option} {path}: is a directory; give a file name, e.g. "
                         f"{path / 'out'}")
    folder = target if directory and target.is_dir() else target.parent
    if not folder.is_dir():
        raise ModelError(f"{option} {path}: directory {folder} does not exist; create it "
                         "first or choose another path")
    if not directory or not target.is_dir():
        check_name_length(folder, target.name, f"{option} {path}")
    try:
        if not os.access(folder, os.W_OK | os.X_OK):
            raise PermissionError(f"no write permission on {folder}")
        _probe(folder)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise ModelError(f"{option} {path}: directory {folder} is not writable ({reason}); "
                         "choose another path") from None


def check_name_length(folder: str | Path, name: str, what: str) -> None:
    """Refuse a file name longer than the file system of ``folder`` takes.

    Parameters
    ----------
    folder : str or Path
        An existing folder (the file system asked).
    name : str
        The file's name.
    what : str
        What named it, for the message (e.g. ``"--json out.json"``).

    Raises
    ------
    ModelError
        If the name is too long.
    """
    try:
        limit = os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        limit = NAME_MAX
    size = len(name.encode("utf-8", "surrogateescape"))
    if size > limit:
        raise ModelError(f"{what}: the file name {name[:40]!r}... is {size} bytes long, and "
                         f"the file system takes at most {limit}; choose a shorter name")


def _same_file(a: str | Path, b: str | Path) -> bool:
    """Whether ``a`` and ``b`` are one file: the same target, or one inode (a hard link)."""
    if write_target(a) == write_target(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_not_input(path: str | Path, what: str, inputs: Sequence[str | Path]) -> None:
    """Refuse an output that is one of the command's input files (by any path to it).

    Parameters
    ----------
    path : str or Path
        The output file.
    what : str
        What named it, for the message (e.g. ``"--json p.toml"``).
    inputs : sequence of str or Path
        The files the command reads.

    Raises
    ------
    ModelError
        If ``path`` is one of them.
    """
    for source in inputs:
        if _same_file(path, source):
            raise ModelError(f"{what}: is the input file {source}; writing there would replace "
                             "it with the results; give another file for the output")


def check_distinct(outputs: Mapping[str, str | Path]) -> None:
    """Refuse two outputs of one command that are one file (each would replace the other).

    Parameters
    ----------
    outputs : mapping what -> path
        Each output file and what named it (e.g. ``{"--json a.json": "a.json"}``).

    Raises
    ------
    ModelError
        If two of them are the same file.
    """
    items = list(outputs.items())
    for i, (what, path) in enumerate(items):
        for other, other_path in items[i + 1:]:
            if _same_file(path, other_path):
                raise ModelError(f"{what} and {other} are one file ({write_target(path)}); "
                                 "give each output its own file")
