"""Safe files: never overwrite without ``force``, never leave a half-written output, never
trust a number or a size that a file claims.

Every file photofit writes goes through :func:`output_transaction` (one file:
:func:`atomic_output`): a command's outputs are staged in a hidden folder beside each target
and moved into place only when every one of them is complete and has the bytes it should; on
an error, Ctrl-C or SIGTERM (the command line turns it into an exception) the staging folder is
removed and no target is touched.

Every JSON file photofit reads goes through :func:`read_json_object`: at most
:data:`LIMITS` ``["json_bytes"]`` bytes, nested at most :data:`MAX_JSON_DEPTH` levels, and
every number finite, of a sensible magnitude (:data:`MAX_JSON_MAGNITUDE`) and at most
:data:`MAX_INT_DIGITS` digits; the error names the field (``camera.width``). Fields with a
tighter physical range are checked by their readers, through :func:`check_number`.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from typing import Any

from ..errors import PhotofitError
from ..validate import MAX_INT_DIGITS, check_number

__all__ = [
    "LIMITS",
    "MAX_JSON_DEPTH",
    "MAX_JSON_MAGNITUDE",
    "MAX_INT_DIGITS",
    "set_limit",
    "check_number",
    "check_output_path",
    "output_transaction",
    "atomic_output",
    "read_json_object",
    "parse_json",
    "JSONSyntaxError",
    "write_bytes",
    "write_text",
    "write_json",
    "finite_json",
    "display_name",
    "read_lines",
]

#: Size caps on inputs; ``set_limit`` (``photofit --max-json-bytes``) raises them.
LIMITS = {"json_bytes": 32 * 2**20, "list_lines": 10_000, "cases": 100_000}
#: Nesting of JSON objects and arrays photofit reads (its own files nest 5 deep).
MAX_JSON_DEPTH = 64
#: The largest magnitude of a JSON number photofit accepts anywhere (no quantity it reads is
#: larger: pixel counts, electrons, seeds and case counts all stay below it).
MAX_JSON_MAGNITUDE = 1e15
#: The most digits of a JSON integer (a 4,300-digit one stops Python's int()):
#: :data:`photofit.validate.MAX_INT_DIGITS`.


def set_limit(name: str, value: int) -> None:
    """Set one of :data:`LIMITS` (a whole number >= 1)."""
    if name not in LIMITS:
        raise PhotofitError(f"name: unknown limit {name!r} (valid: {', '.join(LIMITS)})")
    if isinstance(value, bool) or int(value) != value or value < 1:
        raise PhotofitError(f"{name}: must be a whole number >= 1, got {value}")
    LIMITS[name] = int(value)


def display_name(path: str | os.PathLike[str] | bytes) -> str:
    """A file name as it can be printed on one line (control characters escaped)."""
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    if text.isprintable():
        return text
    return text.encode("unicode_escape").decode("ascii")


class JSONSyntaxError(PhotofitError):
    """Text that is not JSON at all (:func:`parse_json`); its other errors are about values."""


class _HugeInt:
    def __init__(self, digits):
        self.digits = digits


def _parse_int(text):
    digits = len(text.lstrip("-"))
    return _HugeInt(digits) if digits > MAX_INT_DIGITS else int(text)


def _check_tree(value, where, depth=0):
    """Every number of a parsed JSON value finite and of a sensible size (message: the path)."""
    if depth > MAX_JSON_DEPTH:
        raise PhotofitError(f"{where}: nested more than {MAX_JSON_DEPTH} levels deep")
    if isinstance(value, dict):
        for key, item in value.items():
            _check_tree(item, f"{where}.{key}" if where else str(key), depth + 1)
    elif isinstance(value, list):
        for k, item in enumerate(value):
            _check_tree(item, f"{where}[{k}]", depth + 1)
    elif isinstance(value, _HugeInt):
        raise PhotofitError(f"{where}: a {value.digits}-digit integer is out of range")
    elif isinstance(value, float) and not math.isfinite(value):
        raise PhotofitError(f"{where}: not a finite number ({value}; JSON has no NaN or Infinity)")
    elif (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and abs(value) > MAX_JSON_MAGNITUDE
    ):
        raise PhotofitError(
            f"{where}: {value:g} is out of range (larger than {MAX_JSON_MAGNITUDE:g})"
        )


def parse_json(text: str, where: str = "JSON") -> Any:
    """Parse JSON text with the checks of :func:`read_json_object` (the message starts with
    ``where``)."""
    try:
        data = json.loads(text, parse_int=_parse_int, parse_constant=float)
    except RecursionError:
        raise PhotofitError(f"{where}: nested too deeply to read") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise JSONSyntaxError(f"{where}: not valid JSON ({exc})") from None
    try:
        _check_tree(data, "")
    except PhotofitError as exc:
        raise PhotofitError(f"{where}: {exc}") from None
    return data


def check_output_path(path: str | os.PathLike[str], force: bool = False) -> str:
    """Raise :class:`PhotofitError` unless ``path`` can be written.

    The path must not be a folder, its folder must exist and be writable, and an existing file
    is only replaced with ``force``.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise PhotofitError(f"{path}: is a folder, not a file")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise PhotofitError(f"{path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise PhotofitError(f"{path}: the folder {folder} is not writable")
    if os.path.lexists(path) and not force:
        raise PhotofitError(f"{path}: already exists (force=True replaces it)")
    return path


@contextlib.contextmanager
def output_transaction(
    paths: Iterable[str | os.PathLike[str]], force: bool = False
) -> Iterator[dict[str, str]]:
    """Stage several output files; they all move into place at the end, or none does.

    Yields a dict: each target path -> the staged path to write it at (in a hidden staging
    folder beside the target; the staged name keeps the target's suffix, which some writers
    read). When the body returns, every staged file must exist; then each is renamed over its
    target. When the body raises (an error, KeyboardInterrupt, SystemExit), the staging folders
    are removed and no target is touched.
    """
    targets = [check_output_path(p, force) for p in paths]
    staged, folders = {}, {}
    try:
        for path in targets:
            folder = os.path.dirname(os.path.abspath(path))
            if folder not in folders:
                try:
                    folders[folder] = tempfile.mkdtemp(prefix=".photofit-staging-", dir=folder)
                except OSError as exc:
                    raise PhotofitError(
                        f"{path}: cannot write in {folder} ({exc.strerror})"
                    ) from None
            staged[path] = os.path.join(folders[folder], os.path.basename(path))
        try:
            yield dict(staged)
        except OSError as exc:  # a full disk, a file-size limit: name the output, not the stage
            raise PhotofitError(
                _unstaged(
                    f"{display_name(_target_of(exc, staged))}: cannot be written "
                    f"({exc.strerror or exc}; nothing was written)",
                    staged,
                )
            ) from None
        except PhotofitError as exc:  # a writer's message names what the user asked for
            message = _unstaged(str(exc), staged)
            if message != str(exc):
                raise PhotofitError(message) from None
            raise
        umask = os.umask(0)
        os.umask(umask)
        for path, temporary in staged.items():
            if not (os.path.isfile(temporary) or os.path.islink(temporary)):  # a set's links
                raise PhotofitError(f"{path}: was not written")
            if not os.path.islink(temporary):  # a link has no permissions of its own
                os.chmod(temporary, 0o666 & ~umask)  # the usual permissions
            if os.path.lexists(path) and not force:  # appeared while we were writing
                raise PhotofitError(f"{path}: already exists (force=True replaces it)")
        for path, temporary in staged.items():
            os.replace(temporary, path)
    finally:
        for folder in folders.values():
            shutil.rmtree(folder, ignore_errors=True)


def _unstaged(message: str, staged: dict[str, str]) -> str:
    """``message`` with each staged path (a nested writer's target) put back as the output
    it stands for."""
    for path, temporary in sorted(staged.items(), key=lambda item: -len(item[1])):
        message = message.replace(temporary, display_name(path))
    return message


def _target_of(exc: OSError, staged: dict[str, str]) -> str:
    """The output an OSError was about: the target whose staged file (or staging folder) it
    names; else the only target; else the targets' folder."""
    name = os.path.abspath(os.fsdecode(exc.filename)) if exc.filename else None
    for path, temporary in staged.items():
        if name and (name == temporary or name.startswith(temporary + os.sep)):
            return path
    if len(staged) == 1 or not staged:
        return next(iter(staged), "output")
    return os.path.dirname(os.path.abspath(next(iter(staged))))


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str], force: bool = False) -> Iterator[str]:
    """Context manager giving a temporary path to write; it becomes ``path`` on success
    (:func:`output_transaction` of one file)."""
    path = os.fspath(path)
    with output_transaction([path], force) as staged:
        yield staged[path]


def write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` (a staged file) and check that all of it is there.

    A full disk or a quota can make a write look successful; the size read back must match.
    """
    with open(path, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    if os.path.getsize(path) != len(data):
        raise PhotofitError(
            f"{display_name(path)}: only {os.path.getsize(path):,} of "
            f"{len(data):,} bytes were written (disk full?)"
        )


def _read_capped(path, kind, folder_message):
    """A file's bytes, at most :data:`LIMITS` ``["json_bytes"]`` of them (``kind`` names the
    file in that message; ``folder_message`` is said of a folder); one error naming the file."""
    path = os.fspath(path)
    where = display_name(path)
    try:
        size = os.path.getsize(path)
        if size > LIMITS["json_bytes"]:
            raise PhotofitError(
                f"{where}: {size:,} bytes, more than the limit of "
                f"{LIMITS['json_bytes']:,} for {kind} (json_bytes)"
            )
        with open(path, "rb") as handle:
            return handle.read()
    except FileNotFoundError:
        raise PhotofitError(f"{where}: no such file") from None
    except IsADirectoryError:
        raise PhotofitError(f"{where}: {folder_message}") from None


def read_json_object(path: str | os.PathLike[str], what: str = "a JSON object") -> dict[str, Any]:
    """A JSON file's top-level object, with the checks of the module docstring; a missing file,
    a file too large, bad JSON, a bad number or a non-object is one error naming the file."""
    where = display_name(os.fspath(path))
    raw = _read_capped(path, "a JSON file", "is a folder, not a JSON file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PhotofitError(f"{where}: not valid JSON ({exc})") from None
    data = parse_json(text, where)
    if not isinstance(data, dict):
        raise PhotofitError(f"{where}: expected {what}")
    return data


def read_lines(path: str | os.PathLike[str]) -> list[str]:
    """The non-blank lines of a text list (a set's ``filenames.txt``, light lists), stripped;
    at most :data:`LIMITS` ``["list_lines"]`` lines and ``["json_bytes"]`` bytes."""
    where = display_name(os.fspath(path))
    raw = _read_capped(path, "a list", "not a text file")
    try:
        text = raw.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")  # as open()
        lines = [line.strip() for line in text.split("\n") if line.strip()]
    except UnicodeDecodeError:
        raise PhotofitError(f"{where}: not a text file") from None
    if len(lines) > LIMITS["list_lines"]:
        raise PhotofitError(
            f"{where}: {len(lines):,} lines, more than the limit of "
            f"{LIMITS['list_lines']:,} (list_lines)"
        )
    return lines


def write_text(path: str | os.PathLike[str], text: str, force: bool = False) -> None:
    """Write a text file through :func:`atomic_output` (UTF-8, the bytes checked)."""
    with atomic_output(path, force) as temporary:
        write_bytes(temporary, text.encode("utf-8"))


def finite_json(value: Any) -> Any:
    """``value`` with every non-finite float (NaN, ±inf) replaced by None, nested.

    Standard JSON has no NaN or Infinity; other readers refuse Python's extension of it.
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: finite_json(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [finite_json(item) for item in value]
    return value


def write_json(path: str | os.PathLike[str], data: Any, force: bool = False) -> None:
    """Write a JSON file (indented, sorted keys: the same data gives the same bytes).

    Non-finite numbers are written as null (:func:`finite_json`): the file is standard JSON.
    """
    text = json.dumps(finite_json(data), indent=2, sort_keys=True, allow_nan=False)
    write_text(path, text + "\n", force)
