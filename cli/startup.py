"""Start-up of the commands that load photofit's numerical stack.

:func:`collector_paused` runs the heavy imports (NumPy, numba, photofit's kernels, OpenCV,
Pillow) with the garbage collector off, then freezes what they made (``gc.freeze``): the
~100,000 objects of the imported modules live as long as the process, and each collection of
the oldest generation would walk them all again, during the imports and the fit alike.
Cyclic garbage made after the block is collected as usual. The fit of the glossy sample with
its report: 1.69 -> 1.58 CPU-s (whole process, median of 5 alternated, load 21).

:func:`numba_without_yaml` keeps numba's import from importing PyYAML, which its configuration
module imports only to read a ``.numba_config.yaml`` in the current folder: where there is no
such file, about 20 ms of CPU (``python -X importtime``: yaml 17-21 ms of the fit's 0.21 s of
``import numba``) for nothing. With the file there numba imports PyYAML as usual.
"""

from __future__ import annotations

import gc
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["collector_paused", "numba_without_yaml"]


@contextmanager
def collector_paused(first: str = "photofit.pipeline.capture") -> Iterator[None]:
    """Run the block with the garbage collector off, then freeze the objects it left and turn
    the collector back on (as it was). Only where the module ``first`` is not imported yet:
    a process that runs several commands (the tests) freezes once, at its first."""
    if first in sys.modules:
        yield
        return
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if enabled:
            gc.enable()


@contextmanager
def numba_without_yaml() -> Iterator[None]:
    """Run the block with ``import yaml`` failing, where numba and PyYAML are not imported yet
    and the current folder has no ``.numba_config.yaml`` (module docstring); numba's config
    then records that it has no YAML, which it needs only for that file. Afterwards PyYAML
    imports as usual."""
    if "numba" in sys.modules or "yaml" in sys.modules or os.path.exists(".numba_config.yaml"):
        yield
        return
    sys.modules["yaml"] = None  # type: ignore[assignment]  # None: the import raises
    try:
        yield
    finally:
        if "yaml" in sys.modules and sys.modules["yaml"] is None:
            del sys.modules["yaml"]
