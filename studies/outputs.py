"""Output files of the command line: checked before any work, written atomically.

Guarantees (for every subcommand that declares its outputs with ``add_output_argument``):

* before any work, every output path is checked (``check_output``): the suffix is one the
  writer supports, the parent directory exists and a file can be created in it (tested by
  creating and removing a probe file, which also catches read-only file systems and root on
  them; ``check_location``), the path is not a directory, it does not exist unless ``--force``
  is given, and it is neither an input nor another output (compared by ``file_key``, so a link
  to the same file counts; ``check_outputs``, ``claimed_files``);
* writes are atomic (``atomic_output``): the writer fills a temporary file in the same directory
  (same suffix, so writers that pick the format from the suffix work) that is renamed onto the
  target with ``os.replace`` only when the writer returned; on any error or Ctrl-C the temporary
  file is removed, so no partial file is ever left and an existing file stays intact;
* created files get the normal mode ``0o666 & ~umask`` (the temporary file is created with
  ``os.open(..., 0o666)``, not ``mkstemp``'s 0600).
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from rve.errors import InputError

__all__ = ["OutputError", "add_output_argument", "check_output", "check_location", "check_outputs", "claimed_files",
           "file_key", "atomic_output", "write_text"]


class OutputError(InputError):
    """An output path cannot be written (missing or read-only directory, exists, bad suffix)."""


def add_output_argument(parser, *flags: str, suffixes: tuple[str, ...] | Callable[[], tuple[str, ...]], help: str):
    """Add an output-file option to a subcommand ``parser`` and declare it for ``check_outputs``.

    ``suffixes`` is the tuple of accepted suffixes (lower case, with the dot) or a function that
    returns it (evaluated when checking, so that e.g. matplotlib is imported only when needed).
    The first output option also adds ``--force``.
    """
    declared = list(parser.get_default("outputs") or [])
    if not declared:
        parser.add_argument("--force", action="store_true", help="overwrite existing output files")
    shown = f" ({', '.join(suffixes)})" if isinstance(suffixes, tuple) else ""
    action = parser.add_argument(*flags, metavar="FILE", help=help + shown)
    declared.append((action.dest, "/".join(flags), suffixes))
    parser.set_defaults(outputs=declared)
    return action


def _probe(directory: Path) -> None:
    """Create and remove a file in ``directory``: the only test that also holds for root."""
    name = directory / f".vcpm-probe-{secrets.token_hex(6)}"
    fd = os.open(name, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
    os.close(fd)
    os.unlink(name)


def file_key(path) -> object:
    """What identifies the file ``path`` names: ``(device, inode)`` of an existing file (so that a
    symbolic or hard link to it is the same file), else its resolved path."""
    path = Path(path)
    try:
        st = path.stat()
    except OSError:
        return str(path.resolve())
    return (st.st_dev, st.st_ino)


def check_location(path, *, option: str) -> Path:
    """Refuse a ``path`` where no file can be written: a directory, or a parent directory that
    does not exist or where no file can be created (a probe file is created and removed)."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"`{option}` {str(path)!r} is a directory; give a file name.")
    parent = path.parent
    if not parent.is_dir():
        what = "is not a directory" if parent.exists() else "does not exist"
        raise OutputError(f"`{option}` directory {str(parent)!r} {what}; create it first.")
    try:
        _probe(parent)
    except OSError as exc:
        raise OutputError(f"`{option}` directory {str(parent)!r} is not writable ({exc.strerror}).") from None
    return path


def check_output(path, *, option: str, suffixes, force: bool) -> Path:
    """Refuse an output ``path`` that cannot be written; return it as a Path.

    Raises
    ------
    OutputError
        Unsupported suffix, a directory, an existing file without ``force``, a parent directory
        that does not exist or where no file can be created.
    """
    path = Path(path)
    allowed = tuple(suffixes() if callable(suffixes) else suffixes)
    if path.suffix.lower() not in allowed:
        raise OutputError(f"`{option}` must end in one of {', '.join(allowed)}; got {str(path)!r}.")
    if path.is_dir():
        raise OutputError(f"`{option}` {str(path)!r} is a directory; give a file name.")
    if path.exists() and not force:
        raise OutputError(f"`{option}` {str(path)!r} exists; pass --force to overwrite it.")
    return check_location(path, option=option)


def claimed_files(args, inputs=()) -> dict:
    """``{file_key: description}`` of the ``inputs`` ("the input") and of the outputs declared
    with ``add_output_argument`` that ``args`` gives ("`-o/--output`")."""
    claimed = {file_key(p): "the input" for p in inputs}
    for dest, option, _ in getattr(args, "outputs", ()):
        value = getattr(args, dest, None)
        if value is not None:
            claimed.setdefault(file_key(value), f"`{option}`")
    return claimed


def check_outputs(args, inputs: tuple[str, ...] = ()) -> None:
    """Check every output declared with ``add_output_argument`` on the parsed ``args``.

    Also refuses two options naming the same file, or an output that is one of ``inputs`` (also
    through a symbolic or hard link).
    """
    seen = {file_key(p): "the input" for p in inputs}
    for dest, option, suffixes in getattr(args, "outputs", ()):
        value = getattr(args, dest, None)
        if value is None:
            continue
        path = check_output(value, option=option, suffixes=suffixes, force=args.force)
        key = file_key(path)
        if key in seen:
            raise OutputError(f"`{option}` {str(path)!r} is also {seen[key]}; give distinct files.")
        seen[key] = f"`{option}`"


def _temporary(path: Path) -> Path:
    """A new empty file next to ``path`` with the same suffix, mode 0o666 & ~umask."""
    while True:
        tmp = path.with_name(f".{path.stem}.{secrets.token_hex(4)}.tmp{path.suffix}")
        try:
            os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
            return tmp
        except FileExistsError:  # pragma: no cover - 32 random bits collided
            continue


@contextmanager
def atomic_output(path, *, force: bool, option: str = "output") -> Iterator[Path]:
    """Yield a temporary file next to ``path``; rename it onto ``path`` when the block succeeds.

    On an exception (or KeyboardInterrupt) in the block the temporary file is removed and the
    exception propagates; ``path`` is untouched. Without ``force`` a file that appeared at
    ``path`` since ``check_output`` is not overwritten.
    """
    path = Path(path)
    tmp = _temporary(path)
    try:
        yield tmp
        if path.exists() and not force:
            raise OutputError(f"`{option}` {str(path)!r} appeared during the run; pass --force to overwrite it.")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path, text: str, *, force: bool, option: str = "output") -> Path:
    """Write ``text`` to ``path`` atomically (see ``atomic_output``)."""
    with atomic_output(path, force=force, option=option) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)
