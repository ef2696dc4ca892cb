"""Coverage of the 95% intervals on seeded captures, each seed its own scene (see
photofit.bench.coverage): photofit's own model with sensor noise, the same as JPEG, and
pyrender's PBR shading (model mismatch). Fewer and smaller captures than the benchmark's 200 at
128x128 (README: the table); the bounds are the measured values here with room for the binomial
spread of 40 seeds (sd about 0.035 at 95%).

Measured with these seeds: own (96x96) light 1.00, kd 1.00/0.85/0.975, ks 0.90/0.95/0.975, n
1.00, light width ratio 1.09; JPEG (128x128, as in the README's table) light 0.95, kd
0.95/0.975/0.95, ks 0.85/0.95/0.95 (width ratios 0.81/1.08/1.00), n 0.95, light width ratio
0.98 (before photofit.fit.misfit's floors at the noise part's scale for the light and n: light
1.00 (1.81), n 0.975 (1.48); before the leverage-adjusted cluster scores of
photofit.fit.covariance: ks 0.85/0.95/0.85, 0.70/0.84/0.85); pbr (96x96, 40 seeds) light 0.90,
width ratio 1.85 (2.15 before). (Before the per-parameter noise variance, the own light width
ratio was 1.58 and JPEG's 1.93.) The own and vignetting figures are from before the leverage
adjustment; on 60 own 128x128 seeds it left the coverage as it was (ks width ratios
1.19/1.05/0.73 -> 1.32/1.42/0.83, the light's 1.16 -> 1.19).
"""

import numpy as np
import pytest

from photofit.bench.coverage import _summarise, coverage_case


def summary(condition, seeds, size=96):
    return _summarise([coverage_case(condition, seed, size) for seed in range(seeds)])


@pytest.mark.slow  # 10.9 CPU-s measured (40 seeded fits; the bound needs the 40)
def test_own_model_with_noise_covers_90_to_99_percent():
    """The lower bound 0.82: 33 of 40 (measured at least 34). 40 seeds cannot tell 0.99 from
    1.00, so over-coverage is checked on the light's width ratio instead: measured 1.09, 1.58
    with the noise part taken as the largest in the positive semi-definite sense."""
    result = summary("own", 40)
    assert result["failed"] == 0
    for key in ("light", "diffuse_rgb", "specular_rgb", "shininess"):
        coverage = np.array(result[key]["coverage"])
        assert np.all(coverage >= 0.82), (key, coverage)
        assert np.all(np.array(result[key]["width_ratio"]) <= 3.0), (key, result[key])
    assert result["light"]["width_ratio"][0] <= 1.3, result["light"]


@pytest.mark.slow  # 16.2 CPU-s measured (40 seeded fits at 128 px)
def test_jpeg_captures():
    """Measured: light 0.95, kd 0.95/0.975/0.95, ks 0.85/0.95/0.95, n 0.95, width ratios light
    0.98, n 0.98 (photofit.fit.misfit: JPEG's block noise is noise for the light and n; before,
    light 1.00 and n 0.975 with width ratios 1.81 and 1.48, ks 0.875/0.95/0.95; before the
    leverage adjustment of photofit.fit.covariance ks 0.85/0.95/0.85). The bounds 0.82: 33 of
    40; 40 seeds cannot tell 0.99 from 1.00, so the over-coverage is checked on the width
    ratios."""
    result = summary("jpeg", 40, size=128)
    assert result["light"]["coverage"][0] >= 0.85
    assert result["light"]["width_ratio"][0] <= 1.4, result["light"]
    assert result["shininess"]["width_ratio"][0] <= 1.4, result["shininess"]
    assert min(result["diffuse_rgb"]["coverage"]) >= 0.82
    assert min(result["specular_rgb"]["coverage"]) >= 0.82, result["specular_rgb"]
    assert result["shininess"]["coverage"][0] >= 0.85
    for key in ("light", "diffuse_rgb", "specular_rgb", "shininess"):
        assert max(result[key]["width_ratio"]) <= 3.0, (key, result[key])


@pytest.mark.slow  # pyrender renders each seed's scene
def test_pbr_light_cone_holds_the_light():
    """Phong fitted to pyrender's glTF shading (model mismatch). Measured at 96x96 since the
    renderer shades an orthographic camera for its parallel view (55bc3c5): 40 seeds cover
    0.90 with a width ratio 1.85 (2.15 before photofit.fit.misfit's floors for the light, the
    same seeds covered; 2.52 when first measured; 12 seeds: 0.83 and 3.27; the RMS error is
    dominated by one or two seeds, so fewer seeds cannot pin the ratio). The bound 0.82: 33 of
    40."""
    result = summary("pbr", 40)
    assert result["failed"] == 0
    assert result["light"]["coverage"][0] >= 0.82, result["light"]
    assert result["light"]["width_ratio"][0] <= 3.0, result["light"]


@pytest.mark.slow  # 9.1 CPU-s measured (30 seeds with the gain, 12 without; 14.0 with 30)
def test_unmodelled_vignetting_is_fitted():
    """The sensor's vignetting (0.15 in the corners) not undone. The fitted gain takes it
    (a = -0.15 in the sensor's units) and the intervals cover; without the gain the light's
    cone holds the light in few seeds (the comparison line: the test can fail).

    Measured (30 seeds, 96x96): with the gain light 0.933, kd 0.967-1.00, ks 0.933-1.00, n
    0.967, width ratios 1.15-1.86; a -0.149 (RMS error 0.004); without it light 0.333, kd
    0.50-0.567, n 0.40 (width ratios 0.51-0.54). The bound 0.82: 25 of 30. Without the gain
    again in session 10: light 0.133 over the 30 seeds, 0.083 over the first 12 (kd
    0.67-0.75, n 0.17), so the comparison line fits 12 seeds (0.14 CPU-s each) with the bound
    0.5 (6 of 12).
    """
    rows = [coverage_case("vignetting", seed, 96) for seed in range(30)]
    result = _summarise(rows)
    assert result["failed"] == 0
    a = np.array([r["vignetting"] for r in rows])
    assert np.sqrt(np.mean((a + 0.15) ** 2)) < 0.01, a
    for key in ("light", "diffuse_rgb", "specular_rgb", "shininess"):
        coverage = np.array(result[key]["coverage"])
        assert np.all(coverage >= 0.82), (key, coverage)
        assert np.all(np.array(result[key]["width_ratio"]) <= 3.0), (key, result[key])
    without = _summarise(
        [coverage_case("vignetting", seed, 96, fit_vignetting=False) for seed in range(12)]
    )
    assert without["light"]["coverage"][0] < 0.5
