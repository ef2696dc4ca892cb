"""Safe output: never overwrite without ``force``, never leave a half-written file.

Every file photofit writes goes through :func:`atomic_output`: the data is written to a
temporary file beside the target and renamed over it only when complete.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile

from ..errors import PhotofitError

__all__ = ["check_output_path", "atomic_output", "read_json_object", "write_text",
           "write_json", "finite_json"]


def check_output_path(path, force=False):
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
        raise PhotofitError(f"{path}: already exists (use --force to replace it)")
    return path


@contextlib.contextmanager
def atomic_output(path, force=False):
    """Context manager giving a temporary path to write; it becomes ``path`` on success.

    The temporary file keeps ``path``'s suffix (some writers choose the format from it). If the
    body raises, the temporary file is removed and ``path`` is untouched.
    """
    path = check_output_path(path, force)
    folder = os.path.dirname(os.path.abspath(path))
    base, suffix = os.path.splitext(os.path.basename(path))
    try:
        handle, temporary = tempfile.mkstemp(prefix=f".{base}.", suffix=f".part{suffix}",
                                             dir=folder)
    except OSError as exc:
        raise PhotofitError(f"{path}: cannot write in {folder} ({exc.strerror})") from None
    os.close(handle)
    try:
        yield temporary
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        if os.path.lexists(path) and not force:  # appeared while we were writing
            raise PhotofitError(f"{path}: already exists (use --force to replace it)")
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def read_json_object(path, what="a JSON object"):
    """A JSON file's top-level object; a missing file, bad JSON or a non-object is one error."""
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as handle:
            data = json.load(handle)
    except FileNotFoundError:
        raise PhotofitError(f"{path}: no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise PhotofitError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise PhotofitError(f"{path}: expected {what}")
    return data


def write_text(path, text, force=False):
    """Write a text file through :func:`atomic_output` (UTF-8)."""
    with atomic_output(path, force) as temporary:
        with open(temporary, "w", encoding="utf-8") as handle:
            handle.write(text)


def finite_json(value):
    """``value`` with every non-finite float (NaN, ±inf) replaced by None, nested.

    Standard JSON has no NaN or Infinity; other readers refuse Python's extension of it.
    """
    import math

    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: finite_json(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [finite_json(item) for item in value]
    return value


def write_json(path, data, force=False):
    """Write a JSON file (indented, sorted keys: the same data gives the same bytes).

    Non-finite numbers are written as null (:func:`finite_json`): the file is standard JSON.
    """
    text = json.dumps(finite_json(data), indent=2, sort_keys=True, allow_nan=False)
    write_text(path, text + "\n", force)
