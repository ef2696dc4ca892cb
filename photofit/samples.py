"""The sample captures that ship with photofit, found wherever photofit is installed.

The files live in the repository's ``samples/`` folder; the package reaches them as
``photofit/_samples`` (a link in the source tree, a copy in an installed wheel: package data),
through :mod:`importlib.resources`, so ``sample_path("glossy-sphere.png")`` works from any
folder.

Examples
--------
>>> sample_path("glossy-sphere.png").name
'glossy-sphere.png'
>>> "glossy-sphere.png" in sample_names()
True
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .errors import PhotofitError

__all__ = ["sample_path", "sample_names", "SAMPLES_DIR"]

#: The folder inside the package that holds the samples.
SAMPLES_DIR = "_samples"


def _root() -> Path:
    return Path(str(resources.files("photofit").joinpath(SAMPLES_DIR)))


def sample_names() -> list[str]:
    """The bundled files, as paths relative to the samples folder (``"meshes/capsule.obj"``)."""
    root = _root()
    return sorted(
        p.relative_to(root).as_posix()
        for p in root.rglob("*")
        if p.is_file() and p.suffix != ".py" and "__pycache__" not in p.parts
    )


def sample_path(name: str) -> Path:
    """The path of the bundled sample ``name`` (e.g. ``"glossy-sphere.png"``, ``"lights12"``).

    Parameters
    ----------
    name : str
        A file or folder name relative to the samples folder.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    PhotofitError
        When there is no such sample (the message lists the captures there are).
    """
    path = _root() / name
    if ".." in Path(name).parts or not path.exists():
        captures = [
            n
            for n in sample_names()
            if "/" not in n and n.endswith((".png", ".jpg")) and "_mask" not in n
        ]
        raise PhotofitError(f"name: no bundled sample {name!r} (captures: {', '.join(captures)})")
    return path
