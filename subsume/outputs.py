"""Where and how every command writes a file: one policy, in one module (``docs/outputs.md``).

- An output is checked before any work starts: its type (by suffix), its folder (there, a
  folder, writable) and what is at its path, so a mistake costs nothing.
- It is written to a temporary file beside it (``.NAME.XXXXXXXX.tmp``) and renamed into place
  only once whole: a failure (a full disk, say) leaves the old file as it was, and no
  temporary behind.
- An existing file is never replaced without ``force`` (unless the command recognises it as
  its own kind of output, as a new trace may replace an old trace); a symbolic link at the
  path is refused without ``force`` and replaced with it, never followed.
- An input is never also the output, ``force`` or not.
- A folder output (the firmware's sketch folder) is not the current folder, nor a folder that
  holds anything the command did not write there before, unless ``force``; the files in it
  are written as above, so a symbolic link in it is never followed.
- Every refusal and every failure is an :class:`OutputError` (exit status 2) naming the path.

>>> import tempfile
>>> folder = Path(tempfile.mkdtemp())
>>> out = FileOutput.check(folder / "notes.txt", what="the notes")
>>> out.write_text("hello\\n")
>>> (folder / "notes.txt").read_text()
'hello\\n'
>>> try:
...     FileOutput.check(folder / "notes.txt")
... except OutputError as exc:
...     print(str(exc).split(": ", 1)[1])
exists; refusing to overwrite it (choose another path, or add --force)
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import secrets
import stat
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from subsume.errors import UsageError

__all__ = [
    "PICTURES",
    "PNG_OR_SVG",
    "FileOutput",
    "FolderOutput",
    "OutputError",
    "Staged",
    "add_force_option",
    "output_path",
    "print_result",
    "require_stdout",
]


#: The picture formats ``plot``, ``diff`` and ``run --plot`` write (matplotlib's, by suffix).
PICTURES = (".png", ".svg", ".pdf", ".jpg", ".jpeg")
#: The formats of ``timeline`` and ``graph`` (drawn with the Agg or SVG canvas).
PNG_OR_SVG = (".png", ".svg")


class OutputError(UsageError):
    """An output that may not be written where asked, or whose writing failed."""

    exit_code = 2


def output_path(text: str) -> Path:
    """The ``type`` of an ``-o`` option: a path, never the empty one.

    ``Path("")`` is the current folder, which is how ``-o ""`` once wrote into it.
    """
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path names no file or folder")
    return Path(text)


def add_force_option(
    parser: argparse.ArgumentParser,
    help_text: str = "replace a file already at the output's path (docs/outputs.md)",
) -> None:
    """``--force``, into ``args.force``: the one way past the policy's refusals."""
    parser.add_argument("--force", action="store_true", help=help_text)


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def _temporary_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")


def _check_folder(path: Path, folder: Path) -> None:
    """``folder`` is there, is a folder and may be written into (by this process)."""
    try:
        st = folder.stat()
    except FileNotFoundError:
        raise OutputError(
            f"{path}: the folder {folder} does not exist; create it first, or choose another path"
        ) from None
    except OSError as exc:
        raise OutputError(f"{path}: cannot use the folder {folder} ({_reason(exc)})") from None
    if not stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{path}: {folder} is not a folder")
    effective = os.access in os.supports_effective_ids
    if not os.access(folder, os.W_OK | os.X_OK, effective_ids=effective):
        try:
            read_only = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
        except OSError:
            read_only = False
        why = "a read-only file system" if read_only else "permission denied"
        raise OutputError(f"{path}: cannot write into the folder {folder} ({why})")


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return a.resolve() == b.resolve()


@dataclass(frozen=True)
class FileOutput:
    """A file output that passed the policy's checks; write it with :meth:`writing`,
    :meth:`write_bytes`, :meth:`write_text` or :meth:`open` (for a stream)."""

    path: Path
    #: What the messages call it ("the picture", "the trace").
    what: str = "the output"
    force: bool = False
    #: True when something was at the path when it was checked.
    existed: bool = False
    #: Whether a file the command finds at the path is its own kind, and may be replaced.
    replaceable: Callable[[Path], bool] | None = field(default=None, compare=False)
    refusal: str | None = None

    @classmethod
    def check(
        cls,
        path: str | Path,
        *,
        what: str = "the output",
        formats: Sequence[str] | None = None,
        kind: str = "",
        inputs: Iterable[str | Path | None] = (),
        force: bool = False,
        replaceable: Callable[[Path], bool] | None = None,
        refusal: str | None = None,
    ) -> FileOutput:
        """Check ``path`` as an output before any work; raise :class:`OutputError` if it is not.

        ``formats`` are the suffixes the command writes (``kind`` names them in the message:
        "image", "animation"); ``inputs`` the files it reads; ``replaceable`` says whether an
        existing file is the command's own kind of output, which it may replace without
        ``force``, and ``refusal`` how to say that it is not.
        """
        if str(path) == "":
            raise OutputError("an empty path names no file; give a file name")
        p = Path(path)
        for source in inputs:
            if source is not None and str(source) != "" and _same_file(p, Path(source)):
                raise OutputError(f"{p}: is also an input ({source}); write {what} to another path")
        if formats is not None and p.suffix.lower() not in formats:
            what_kind = f"{kind} format" if kind else "format"
            raise OutputError(f"{p}: unknown {what_kind} '{p.suffix}' (use {', '.join(formats)})")
        existed = True
        try:
            st = p.lstat()
        except FileNotFoundError:
            existed = False
        except OSError as exc:
            raise OutputError(f"{p}: cannot write {what} here ({_reason(exc)})") from None
        out = cls(p, what, force, existed, replaceable, refusal)
        if existed:
            out._check_existing(st)
        _check_folder(p, p.parent)
        return out

    @classmethod
    def of(cls, target: str | Path | FileOutput, **check: Any) -> FileOutput:
        """``target`` as a checked output: one already checked as it is, a path checked with
        ``force`` (the Python API replaces a file, as ``savefig`` does, but atomically)."""
        if isinstance(target, FileOutput):
            return target
        return cls.check(target, force=True, **check)

    @property
    def format(self) -> str:
        """The suffix without its dot, lower case: what to tell a library that writes."""
        return self.path.suffix[1:].lower()

    def _check_existing(self, st: os.stat_result) -> None:
        p = self.path
        if stat.S_ISLNK(st.st_mode):
            if not self.force:
                raise OutputError(
                    f"{p}: is a symbolic link; refusing to replace it (choose another path, or"
                    " add --force, which replaces the link and never writes where it points)"
                )
            return
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(
                f"{p}: cannot write {self.what} here: it is a folder; give a file name"
            )
        if not stat.S_ISREG(st.st_mode):
            raise OutputError(f"{p}: not a regular file; give a file path for {self.what}")
        if self.force or (self.replaceable is not None and self.replaceable(p)):
            return
        raise OutputError(
            f"{p}: {self.refusal or 'exists; refusing to overwrite it'}"
            " (choose another path, or add --force)"
        )

    def _recheck(self) -> None:
        """Just before the rename: a file that appeared meanwhile is not replaced either."""
        if self.force:
            return
        try:
            st = self.path.lstat()
        except FileNotFoundError:
            return
        self._check_existing(st)

    def failure(self, exc: OSError) -> OutputError:
        """The one-line error for ``exc``, raised while writing: what is left at the path."""
        left = "the file there is left as it was" if self.existed else "nothing was written"
        return OutputError(f"{self.path}: cannot write {self.what} ({_reason(exc)}); {left}")

    def open(self) -> Staged:
        """A temporary file beside :attr:`path`, open for writing bytes."""
        return Staged(self)

    @contextlib.contextmanager
    def writing(self) -> Iterator[Path]:
        """The temporary file's path, for a library that writes by path (``savefig``).

        Give the library the format explicitly: the temporary's suffix is ``.tmp``. On a
        normal exit the file is renamed into place; on an exception it is removed.
        """
        staged = Staged(self)
        staged.close_file()
        with staged.committing():
            yield staged.tmp

    def write_bytes(self, data: bytes) -> None:
        with self.open().committing() as staged:
            staged.write(data)

    def write_text(self, text: str) -> None:
        self.write_bytes(text.encode("utf-8"))


class Staged:
    """One output being written: a temporary file that :meth:`commit` renames into place
    and :meth:`discard` removes."""

    def __init__(self, output: FileOutput) -> None:
        self.output = output
        self.tmp = _temporary_name(output.path)
        try:
            # 0o666 with the umask applied: the mode a plain open() would give.
            fd = os.open(self.tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except OSError as exc:
            raise output.failure(exc) from None
        self.file: IO[bytes] | None = os.fdopen(fd, "wb")
        self.done = False
        #: True once :meth:`place_early` put the file at the path before it was whole.
        self.placed = False

    def write(self, data: bytes) -> None:
        assert self.file is not None
        try:
            self.file.write(data)
        except OSError as exc:
            self.discard()
            raise self.output.failure(exc) from None

    def place_early(self) -> bool:
        """Put a stream at its path before it is whole, where nothing can be lost: only when
        the path holds nothing. Later writes go on there; :meth:`discard` then removes it.

        For a trace that grows while a long run goes on (so that it can be followed, and a
        ``kill -9`` leaves its lines); a file that would replace another waits for
        :meth:`commit`.
        """
        if self.done or self.placed or self.output.existed:
            return self.placed
        try:
            if self.file is not None:
                self.file.flush()
            # Another process may have made the path since the check: then wait.
            os.link(self.tmp, self.output.path)
        except FileExistsError:
            return False
        except OSError as exc:
            if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
                self.discard()
                raise self.output.failure(exc) from None
            return False  # a file system without hard links: the file waits for commit
        with contextlib.suppress(FileNotFoundError):
            self.tmp.unlink()
        self.tmp = self.output.path
        self.placed = True
        return True

    def close_file(self) -> None:
        if self.file is not None:
            self.file.close()
            self.file = None

    def commit(self) -> None:
        """Flush to the disk and rename into place (the old file stays until then)."""
        if self.done:
            return
        try:
            if self.file is not None:
                self.file.flush()
                os.fsync(self.file.fileno())
                self.close_file()
            else:
                fd = os.open(self.tmp, os.O_RDONLY)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
            if not self.placed:
                self.output._recheck()
                os.replace(self.tmp, self.output.path)
        except OSError as exc:
            self.discard()
            raise self.output.failure(exc) from None
        except BaseException:
            self.discard()
            raise
        self.done = True

    def discard(self) -> None:
        """Remove the temporary file (or the early-placed one): the path keeps what it had."""
        if self.done:
            return
        self.done = True
        if self.file is not None:
            with contextlib.suppress(OSError):
                self.file.close()
            self.file = None
        with contextlib.suppress(FileNotFoundError):
            self.tmp.unlink()

    @contextlib.contextmanager
    def committing(self) -> Iterator[Staged]:
        """Commit on a normal exit; discard on an exception (an ``OSError`` about the
        temporary file becomes an :class:`OutputError`)."""
        try:
            yield self
        except OSError as exc:
            self.discard()
            if exc.filename is None or str(exc.filename) == str(self.tmp):
                raise self.output.failure(exc) from None
            raise
        except BaseException:
            self.discard()
            raise
        self.commit()


# -- folders ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class FolderOutput:
    """A folder of files (a sketch folder) that passed the checks; :meth:`write` it."""

    path: Path
    what: str = "the folder"
    force: bool = False

    @classmethod
    def check(
        cls,
        path: str | Path,
        names: Iterable[str],
        *,
        what: str = "the folder",
        force: bool = False,
        ours: Callable[[Path], bool] | None = None,
        ours_is: str = "written by subsume",
    ) -> FolderOutput:
        """Check ``path`` as a folder to write ``names`` into, before any work.

        Refused: the empty path always; the current folder, a folder holding anything
        ``ours`` does not recognise as the command's earlier output, and any of ``names``
        that is a symbolic link, unless ``force``; one of ``names`` that is a folder or a
        special file always.
        """
        if str(path) == "":
            raise OutputError("an empty path names no folder; give a folder of its own")
        p = Path(path)
        try:
            st = p.stat()
        except FileNotFoundError:
            _check_creatable(p)
            return cls(p, what, force)
        except OSError as exc:
            raise OutputError(f"{p}: cannot write {what} here ({_reason(exc)})") from None
        if not stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{p}: exists and is not a folder; give a folder for {what}")
        if not force and _same_file(p, Path.cwd()):
            raise OutputError(
                f"{p}: is the current folder; give {what} a folder of its own (or add --force)"
            )
        entries = sorted(os.listdir(p))
        if entries and not force and not (ours is not None and ours(p)):
            raise OutputError(
                f"{p}: is not empty and not a folder {ours_is} ({entries[0]}"
                f"{' and more' if len(entries) > 1 else ''} in it); refusing to write into it"
                " (choose a new folder, or add --force)"
            )
        for name in names:
            # The folder is accepted: its files may be replaced, but not a link among them.
            FileOutput.check(p / name, what=what, force=force, replaceable=_any)
        _check_folder(p, p)
        return cls(p, what, force)

    def write(self, files: Mapping[str, str]) -> list[Path]:
        """Write every file, each whole or not at all: all are staged, then all renamed.

        A failure leaves the folder as it was (a folder made for it is removed again).
        """
        created = _make_folders(self.path)
        staged: list[Staged] = []
        try:
            for name, text in files.items():
                out = FileOutput.check(self.path / name, what=f"{self.what}'s {name}", force=True)
                s = out.open()
                staged.append(s)
                s.write(text.encode("utf-8"))
            for s in staged:
                s.commit()
        except BaseException:
            for s in staged:
                s.discard()
            for folder in reversed(created):
                with contextlib.suppress(OSError):
                    folder.rmdir()
            raise
        return [self.path / name for name in files]


def _any(path: Path) -> bool:
    return True


def _check_creatable(path: Path) -> None:
    """A missing folder may be made: its nearest existing ancestor is a writable folder."""
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    _check_folder(path, ancestor)


def _make_folders(path: Path) -> list[Path]:
    """Make ``path`` and its missing parents; return those made, outermost first."""
    missing: list[Path] = []
    p = path
    while not p.exists():
        missing.append(p)
        p = p.parent
    made: list[Path] = []
    try:
        for folder in reversed(missing):
            folder.mkdir()
            made.append(folder)
    except OSError as exc:
        for folder in reversed(made):
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise OutputError(f"{path}: cannot make the folder ({_reason(exc)})") from None
    return made


# -- standard output -------------------------------------------------------------------------


def require_stdout(option: str) -> None:
    """Refuse, before any work, an ``option`` that prints its result when stdout is closed."""
    if sys.stdout is None:
        raise OutputError(
            f"standard output is closed, so {option} has nowhere to print its result;"
            " run it with stdout open"
        )


def print_result(text: str, end: str = "\n") -> None:
    """Print a command's result and flush it; a failure is an :class:`OutputError`.

    A closed pipe (``| head``) is left to the caller, as every command treats it.
    """
    if sys.stdout is None:
        raise OutputError("standard output is closed: the result was not printed")
    try:
        print(text, end=end)
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except OSError as exc:
        if exc.errno == errno.EPIPE:
            raise
        raise OutputError(f"cannot write the result to standard output ({_reason(exc)})") from None
