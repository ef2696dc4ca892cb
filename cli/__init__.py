"""The ``photofit`` command line (installed as the ``photofit_cli`` package).

Importing it sets up the command's process, before NumPy loads; none of it changes a result:

* OpenBLAS runs single-threaded (``OPENBLAS_NUM_THREADS=1``, unless the environment says
  otherwise). The commands' matrix products are tall and thin (pixels by 3 to 9 parameters);
  OpenBLAS's threads only spin on them: 0.5 s of CPU in the fit of a 512² capture with its
  report (3.8 -> 3.3 s, the same bytes written). Independent work runs in processes
  (``--jobs``) instead.
* The garbage collector is frozen when the interpreter exits (an :mod:`atexit` handler, registered
  first so that it runs after every other): the shutdown's collections then skip numba's
  objects, which cost 0.25 s of CPU per command (the fit of the sample 2.21 -> 1.96 s, a
  render 1.30 -> 1.06 s). The objects are still freed; only unreachable cycles are left to the
  process's end, where Python does not promise to finalise them anyway.
"""

import atexit
import gc
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
atexit.register(gc.freeze)
