"""The rasterizer's numba kernels are compiled once and loaded from the cache by later processes."""

from photofit.bench.speed import _scene, cold_start_report
from photofit.raster import render


def test_a_new_process_loads_the_kernels_instead_of_compiling():
    mesh, camera, material, light = _scene(32, 1)
    render(mesh, camera, material, light, "phong")  # compiles (or loads) and fills the cache
    report = cold_start_report()
    assert report["misses"] == 0, report
    assert report["hits"] >= 2, report
