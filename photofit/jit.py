"""The numba boundary: how photofit's numba kernels are loaded, and how arrays are handed to them.

Loading cached kernels without numba's compiler set-up
-------------------------------------------------------
numba's cache loader refreshes the CPU target before it reads a cached kernel: it imports and
installs every typing and lowering registry numba has (about 0.5 CPU-s, with scipy.linalg), which
only *compiling* needs. A kernel read from the cache is machine code that calls numba's runtime
(NRT) and C helpers; both are set up without the registries (the helpers when the target context
is created, the NRT by ``rtsys.initialize``). Importing this module makes numba's
``Cache.load_overload`` initialise only the NRT and read the kernel, for photofit's own kernels
(a kernel of any other module, a user's, loads as numba loads it); a cache miss still compiles
through numba's compiler, which refreshes the target in full itself
(``numba.core.compiler.compile_extra``), and a load that fails this way is retried with the full
refresh. photofit's kernels use no ``objmode`` block (which would need the Python-object
registries at load; ``tests/test_jit_cache.py`` checks the source). A kernel whose machine
code calls numba's BLAS/LAPACK helpers gets SciPy's BLAS/LAPACK modules imported before it
loads (:func:`_read_cached_kernel`). The CLI's ``render`` went from
0.83–1.01 to 0.28–0.33 CPU-s of work after start-up with byte-identical output. Set
``PHOTOFIT_NUMBA_FULL_REFRESH=1`` for numba's own loader (the same results, slower).

numba compiles a kernel once per signature, and a read-only array (a
:class:`photofit.raster.Fragments` view, ``np.broadcast_to``'s result, a file reader's array)
is a numba type of its own, as is a non-contiguous one: a kernel given both kinds is compiled,
and loaded from the cache, twice. Every Python wrapper of a kernel passes the arrays the kernel
reads through :func:`readonly`, so each kernel has one signature per dtype.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
import threading

import numpy as np
from llvmlite.binding import ffi
from numba.core import caching, environment
from numba.core.runtime import rtsys
from numpy.typing import ArrayLike

__all__ = ["readonly", "load_cached_kernels_lazily", "drop_llvm_lock_events"]

_NUMBA_LOAD_OVERLOAD = caching.Cache.load_overload


def _load_overload_lazily(self, sig, target_context):
    """numba's ``Cache.load_overload`` without the target's registry refresh (see the module),
    for photofit's own kernels; any other numba code in the process loads as numba does."""
    module = getattr(getattr(self, "_py_func", None), "__module__", None) or ""
    if not module.startswith("photofit."):
        return _NUMBA_LOAD_OVERLOAD(self, sig, target_context)
    rtsys.initialize(target_context)
    try:
        with self._guard_against_spurious_io_errors():
            return _read_cached_kernel(self, sig, target_context)
    except Exception:
        # numba's own loader, which refreshes first: the same kernel, or numba's own error
        return _NUMBA_LOAD_OVERLOAD(self, sig, target_context)


def _read_cached_kernel(cache, sig, target_context):
    """numba's ``Cache._load_overload``, with SciPy's BLAS/LAPACK modules imported first for a
    kernel whose machine code calls numba's BLAS or LAPACK helpers (``numba_x…``,
    ``numba_ez_…``). Those helpers import ``scipy.linalg.cython_blas``/``cython_lapack`` at
    their first call, from C; numba's registry refresh imported them before, and an interrupt
    landing in that import from C is a fatal error ("BLAS wrapper returned with an error").
    Imported here, the import is Python's, and an interrupt in it is an ordinary one."""
    if not cache._enabled:
        return None
    _reading.active = True
    try:
        data = cache._cache_file.load(cache._index_key(sig, target_context.codegen()))
    finally:
        _reading.active = False
    if data is None:
        return None
    if _calls_blas_or_lapack(data):
        import_blas_lapack()
    return cache._impl.rebuild(target_context, data)


#: Set while this thread unpickles one of photofit's cached kernels (:func:`_read_cached_kernel`).
_reading = threading.local()
_NUMBA_REBUILD_ENV = environment._rebuild_env


def _rebuild_env_unimported(modname, consts, env_name):
    """numba's ``_rebuild_env`` (the unpickler of a kernel's :class:`numba.core.environment.
    Environment`), without importing a numba module of its own that is not imported yet, while
    one of photofit's kernels is read. A kernel's machine code names the environments of the
    numba functions it inlined (``numba.np.arrayobj``'s array constructors, ``numba.np.
    npyimpl``'s ufunc loops); numba imports each such module only to hand its globals to the
    environment, which only object-mode code reads (numba's ``pylowering``): photofit's
    kernels are nopython (``tests/test_jit_cache.py`` checks that they use no ``objmode``).
    Those imports were 0.04 CPU-s of the glossy sample's fit (``numba.np.arrayobj`` with
    ``numba.cpython.charseq`` and ``unicode``, ``numba.np.npyimpl`` with its ufunc table). The
    environment gets the module's name for globals (numba's test of a cacheable environment)
    and the pickled constants, as numba's does; any other environment is numba's own."""
    if (
        getattr(_reading, "active", False)
        and modname
        and modname.startswith("numba.")
        and modname not in sys.modules
        and environment.lookup_environment(env_name) is None
    ):
        env = environment.Environment({"__name__": modname})
        env.consts[:] = consts
        env.env_name = env_name
        environment.Environment._memo[env_name] = env
        return env
    return _NUMBA_REBUILD_ENV(modname, consts, env_name)


# numba's name: an environment pickled into a new cache entry names numba's function, which a
# process without photofit unpickles as numba does
_rebuild_env_unimported.__module__ = _NUMBA_REBUILD_ENV.__module__
_rebuild_env_unimported.__qualname__ = _NUMBA_REBUILD_ENV.__qualname__
environment._rebuild_env = _rebuild_env_unimported

#: Held while :func:`import_blas_lapack` loads the modules: one thread loads them, once.
_BLAS_LOCK = threading.Lock()


def import_blas_lapack() -> None:
    """Import ``scipy.linalg.cython_blas`` and ``cython_lapack``, the modules numba's BLAS and
    LAPACK helpers take their function pointers from, without running ``scipy.linalg``'s
    ``__init__`` where that package is not imported yet: it imports all of scipy.linalg and
    SciPy's array-API layer (``numpy.f2py``, ``numpy.testing``), 0.19 of the 0.21 CPU-s the
    import took on the glossy sample's fit. The two extension modules are loaded from
    scipy.linalg's folder under their own names (about 5 ms); a later ``import scipy.linalg``
    finds them in ``sys.modules``. Anything unexpected (no such file, a SciPy laid out
    otherwise) falls back to the plain import."""
    names = ("scipy.linalg.cython_blas", "scipy.linalg.cython_lapack")
    with _BLAS_LOCK:  # kernels load in threads too (fit.lightset_solve.load_kernels)
        if "scipy.linalg" not in sys.modules:
            try:
                _load_extensions_alone(names)
            except Exception:  # the plain import below, as before
                pass
    # start-up cost: scipy.linalg only for the kernels that call BLAS/LAPACK
    import scipy.linalg.cython_blas  # noqa: F401
    import scipy.linalg.cython_lapack  # noqa: F401


def _load_extensions_alone(names: tuple[str, ...]) -> None:
    """Load compiled submodules of ``scipy.linalg`` into ``sys.modules`` without the package's
    ``__init__`` (:func:`import_blas_lapack`); nothing when they are loaded already."""
    if all(name in sys.modules for name in names):
        return
    import scipy  # start-up cost: SciPy's top package only (17 ms), where BLAS is needed

    folder = os.path.join(os.path.dirname(scipy.__file__), "linalg")
    # before the first load: a submodule loaded before a later one fails still becomes an
    # attribute of scipy.linalg once that package is imported
    if not any(isinstance(finder, _LinalgAttributes) for finder in sys.meta_path):
        sys.meta_path.insert(0, _LinalgAttributes(names))
    for name in names:
        if name in sys.modules:
            continue
        spec = importlib.machinery.PathFinder.find_spec(name, [folder])
        if spec is None or not isinstance(spec.loader, importlib.machinery.ExtensionFileLoader):
            raise ImportError(name)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise


class _LinalgAttributes:
    """A meta-path finder that, when ``scipy.linalg`` is imported after
    :func:`_load_extensions_alone`, sets the already loaded submodules as its attributes (as
    importing them after it would have). It removes itself when the package's module is
    executed, not when it is only looked up (``importlib.util.find_spec`` probes too)."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names

    def find_spec(self, fullname, path=None, target=None):  # noqa: ANN001, ANN201
        if fullname != "scipy.linalg":
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is None or spec.loader is None:
            return spec
        run, names, finder = spec.loader.exec_module, self.names, self

        def exec_module(module):  # noqa: ANN001, ANN202
            if finder in sys.meta_path:
                sys.meta_path.remove(finder)
            run(module)
            for name in names:
                if name in sys.modules and not hasattr(module, name.rsplit(".", 1)[1]):
                    setattr(module, name.rsplit(".", 1)[1], sys.modules[name])

        spec.loader.exec_module = exec_module
        return spec


def _calls_blas_or_lapack(data: tuple) -> bool:
    """Whether a cached kernel's object code names numba's BLAS/LAPACK helpers (True where the
    cache entry's layout is not the one known: the import is then made to be safe)."""
    try:
        blobs = [part for part in data[0][2] if isinstance(part, bytes)]
    except (TypeError, IndexError, KeyError):
        return True
    return not blobs or any(b"numba_x" in blob or b"numba_ez_" in blob for blob in blobs)


def load_cached_kernels_lazily(enable: bool = True) -> bool:
    """Make numba read cached kernels without refreshing its compiler's registries.

    Parameters
    ----------
    enable : bool
        True installs the lazy loader, False restores numba's own.

    Returns
    -------
    bool
        Whether the lazy loader is installed: False when asked, when
        ``PHOTOFIT_NUMBA_FULL_REFRESH`` is set, or when this numba has no
        ``Cache._load_overload`` to call (numba's own loader is kept then).
    """
    lazy = (
        enable
        and not os.environ.get("PHOTOFIT_NUMBA_FULL_REFRESH")
        and hasattr(caching.Cache, "_load_overload")
        and hasattr(caching.Cache, "_guard_against_spurious_io_errors")
    )
    loader = _load_overload_lazily if lazy else _NUMBA_LOAD_OVERLOAD
    caching.Cache.load_overload = loader  # type: ignore[method-assign]
    return lazy


load_cached_kernels_lazily()


def drop_llvm_lock_events() -> int:
    """Unregister numba's callbacks on llvmlite's lock (``numba.core.base``'s
    ``_initialize_llvm_lock_event``): every call into LLVM broadcast a ``numba:llvm_lock``
    start and end event, only so that a compilation's metadata can say how long it held the
    lock. A cached kernel's load makes about 160 such calls (the glossy sample's fit, 17 loads,
    2,714 calls): 0.141 -> 0.120 CPU-s of loading (session 10). Nothing else reads
    the events; a compilation's ``llvm_lock`` time then reads 0. Returns how many callback
    pairs were removed (0 where llvmlite's lock is laid out otherwise: nothing is changed)."""
    try:
        pairs = list(ffi.lib._lock._cblist)
    except Exception:  # another llvmlite: its callbacks are left as they are
        return 0
    removed = 0
    for acquire, release in pairs:
        if "_initialize_llvm_lock_event" in getattr(acquire, "__qualname__", ""):
            ffi.unregister_lock_callback(acquire, release)
            removed += 1
    return removed


drop_llvm_lock_events()


def readonly(array: ArrayLike) -> np.ndarray:
    """``array`` as a read-only, C-contiguous view: no copy unless it is not contiguous (the
    caller's array keeps its own flags).

    Examples
    --------
    >>> a = np.arange(3.0)
    >>> view = readonly(a)
    >>> view.flags.writeable, a.flags.writeable, np.shares_memory(view, a)
    (False, True, True)
    """
    view = np.ascontiguousarray(array).view()
    view.flags.writeable = False
    return view
