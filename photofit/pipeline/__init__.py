"""The steps users run on folders: read with :mod:`photofit.io`, solve with the maths below.

Layers import downward: :mod:`photofit.fit`, :mod:`photofit.stereo`, :mod:`photofit.geometry`,
:mod:`photofit.model` and :mod:`photofit.raster` never read or write files; the modules here
do (through :mod:`photofit.io`) and hand arrays to them. The command line (``cli/``) sits on
top.

* :mod:`photofit.pipeline.capture` — one capture (an image and its sidecar, or an image whose
  sphere is found in it) to the single-image fit (``photofit fit CAPTURE``);
* :mod:`photofit.pipeline.lightset` — a light set on disk to the joint fit and back
  (``photofit lights``, ``photofit fit DIR``);
* :mod:`photofit.pipeline.normals` — photometric stereo on a DiLiGenT-layout folder and its
  outputs (``photofit normals``).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

from ..errors import PhotofitError
from ..io.images import read_stored

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    import numpy as np

    from ..io.diligent import LightSet

__all__ = ["read_set_images"]


def read_set_images(
    light_set: LightSet,
    shape: tuple[int, int],
    against: str,
    pick: Callable[[str, np.ndarray, int], Any],
    jobs: int = 2,
    pixels: np.ndarray | None = None,
) -> Iterator[Any]:
    """Read every image of a light set in a thread pool, each checked for its size.

    Parameters
    ----------
    light_set : photofit.io.diligent.LightSet
    shape : (int, int)
        The (height, width) every image must have.
    against : str
        What that size is, for the message (``"the set's"``, ``"the mask"``).
    pick : callable
        ``pick(path, image, bit_depth)``, run in the worker threads (the decoders release the
        GIL): what to keep of each image.
    jobs : int
        Threads.
    pixels : (P,) int array, optional
        Flat pixel indices: ``image`` is then only their (P, 3) float32 values, picked from the
        decoded samples before they are converted (:class:`photofit.io.images.StoredImage`:
        the same numbers as the whole frame's at those pixels, without converting it).

    Yields
    ------
    What ``pick`` returns, in the order of the files (any number of threads gives the same
    result). At most ``2 jobs`` images are decoded ahead of the caller, so a ``pick`` that
    keeps whole frames holds a few of them, not the set.
    """

    def one(index):
        path = light_set.image_path(index)
        stored = read_stored(path, fast_png=True)  # the set's fit has loaded numba
        if stored.shape != tuple(shape):
            height, width = stored.shape
            raise PhotofitError(
                f"{path}: image is {width}x{height}, {against} {shape[1]}x{shape[0]}"
            )
        return pick(path, stored.values(pixels), stored.bit_depth)

    count = len(light_set.filenames)
    ahead = 2 * max(int(jobs), 1)  # images decoded ahead of the reader: memory stays bounded
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        pending = deque(pool.submit(one, index) for index in range(min(ahead, count)))
        following = iter(range(len(pending), count))
        try:
            while pending:
                done = pending.popleft().result()
                index = next(following, None)
                if index is not None:
                    pending.append(pool.submit(one, index))
                yield done
        finally:  # an error, or a reader that stopped early: nothing more is decoded
            for future in pending:
                future.cancel()
