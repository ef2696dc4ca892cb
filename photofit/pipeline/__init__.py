"""The steps users run on folders: read with :mod:`photofit.io`, solve with the maths below.

Layers import downward: :mod:`photofit.fit`, :mod:`photofit.stereo`, :mod:`photofit.geometry`,
:mod:`photofit.model` and :mod:`photofit.raster` never read or write files; the modules here
do (through :mod:`photofit.io`) and hand arrays to them. The command line (``cli/``) sits on
top.

* :mod:`photofit.pipeline.lightset` — a light set on disk to the joint fit and back
  (``photofit lights``, ``photofit fit DIR``);
* :mod:`photofit.pipeline.normals` — photometric stereo on a DiLiGenT-layout folder and its
  outputs (``photofit normals``).
"""

__all__: list[str] = []
