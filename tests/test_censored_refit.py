"""The refit with the measured clip noise, only for the candidates that can still win
(:func:`photofit.fit.bounds.refit_in_contention`): the same choice and the same winner's
numbers as refitting every candidate, and the one rule it rests on.

Measured: on the glossy sample (127 clipped pixels, Phong chosen) and clipped captures at 8 and
16 bits under "auto" the winner's every number is identical to the bit; Lambert is left with
its first fit, whose RSS is 1e-8 to 1.4% below its refit's (the refit can only raise it).
"""

import numpy as np
import pytest

from photofit.bench.coverage import clipped_capture
from photofit.fit import bounds, fit
from photofit.fit.bounds import tobit_terms
from photofit.pipeline.capture import fit_capture
from photofit.samples import sample_path


def _winner(data):
    keep = ("light", "diffuse_rgb", "ambient_rgb", "specular_rgb", "shininess", "metrics")
    out = {key: data.get(key) for key in keep}
    out["metrics"] = {k: v for k, v in data["metrics"].items() if k != "fit_time_s"}
    return out, data["model_selection"]["chosen"], data["warnings"]


def _fits():
    yield lambda: fit_capture(sample_path("glossy-sphere.png"))
    for n, bits in ((20, 8), (500, 16)):
        image, scene, _ = clipped_capture(n, 0.2, bits, seed=n + bits)
        yield lambda image=image, scene=scene: fit(image, scene.camera, scene.geometry)


@pytest.mark.parametrize("case", range(3))
def test_the_same_choice_and_numbers_as_refitting_every_candidate(case, monkeypatch):
    run = list(_fits())[case]
    some = run().data
    assert some["metrics"]["pixels_censored"] > 0
    # the rule can fail: some candidate kept its first fit
    assert some["model_selection"].get("not_refitted"), some["model_selection"]
    monkeypatch.setattr(bounds, "CONTENTION_RSS", 1.0)  # any RSS may be lost: refit them all
    every = run().data
    assert "not_refitted" not in every["model_selection"]
    assert _winner(some) == _winner(every)
    for name in some["model_selection"]["not_refitted"]:
        first = some["model_selection"]["candidates"][name]["rss"]
        refitted = every["model_selection"]["candidates"][name]["rss"]
        assert first <= refitted * (1 + 1e-6), (name, first, refitted)  # module docstring


def test_the_noise_only_raises_a_censored_cost():
    # -2 sigma^2 ln Phi((m - c)/sigma) >= max(c - m, 0)^2 (bounds' docstring), for any sigma
    rng = np.random.default_rng(7)
    model, level = rng.uniform(0, 1, 20000), rng.uniform(0, 1, 20000)
    for sigma in (1e-4, 1e-2, 0.3):
        with_noise = tobit_terms(model, level, sigma)[0]
        limit = tobit_terms(model, level, 0.0)[0]
        assert np.all(with_noise >= limit)
