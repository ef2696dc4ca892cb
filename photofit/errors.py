"""The one error type photofit raises for problems with what a user gave it.

Every message is one line that names the file or argument and what is wrong; the command line
prints it after ``photofit: error:`` and exits with status 2.
"""

from collections.abc import Iterable
from typing import Any

__all__ = ["PhotofitError", "check_choice"]


class PhotofitError(ValueError):
    """Bad input: a file, an argument or a value that photofit cannot use.

    The message is a single line naming the offending input, e.g.
    ``"mesh.obj: no faces"`` or
    ``"shading: unknown value 'smooth' (valid: flat, gouraud, phong)"``.
    """


def check_choice(name: str, value: Any, valid: Iterable[Any]) -> Any:
    """Return ``value`` if it is one of ``valid``, else raise a :class:`PhotofitError`.

    Parameters
    ----------
    name : str
        The argument's name as the user knows it (``"shading"``, ``"--renderer"``).
    value : str
        The value given.
    valid : iterable of str
        The accepted values, listed in the message.
    """
    valid = list(valid)
    if value not in valid:
        raise PhotofitError(f"{name}: unknown value {value!r} (valid: {', '.join(valid)})")
    return value
