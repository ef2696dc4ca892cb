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

__all__ = ["read_set_images"]


def read_set_images(light_set, shape, against, pick, jobs=2):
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

    Yields
    ------
    What ``pick`` returns, in the order of the files (any number of threads gives the same
    result).
    """
    from concurrent.futures import ThreadPoolExecutor

    from ..errors import PhotofitError
    from ..io.images import read_image

    def one(index):
        path = light_set.image_path(index)
        image, bit_depth = read_image(path)
        if image.shape[:2] != tuple(shape):
            raise PhotofitError(f"{path}: image is {image.shape[1]}x{image.shape[0]}, {against} "
                                f"{shape[1]}x{shape[0]}")
        return pick(path, image, bit_depth)

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        yield from pool.map(one, range(len(light_set.filenames)))
