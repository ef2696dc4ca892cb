"""One clip policy (photofit.clip.ClipPolicy) for the fit, the report and the benchmark."""

import numpy as np
import pytest

from photofit.bench.coverage import clipped_capture
from photofit.clip import DEFAULT_CLIP, ClipPolicy
from photofit.errors import PhotofitError
from photofit.fit import fit


def test_the_policy_is_the_fits_loose_arguments_in_one_object():
    image, scene, _ = clipped_capture(100, 0.5, 16, seed=11, size=96)
    for treatment, censor in (("censored", True), ("dropped", False)):
        loose = fit(
            image,
            scene.camera,
            scene.geometry,
            model="phong",
            saturation=0.95,
            clip_margin_px=2,
            censor=censor,
        ).data
        policy = fit(
            image, scene.camera, scene.geometry, model="phong", clip=ClipPolicy(0.95, 2, treatment)
        ).data
        for block in ("shininess", "specular_rgb", "light"):
            assert policy[block] == loose[block], (treatment, block)
        assert policy["metrics"]["pixels_censored"] == loose["metrics"]["pixels_censored"]
        assert (policy["metrics"]["pixels_censored"] > 0) == censor
    # the policy is used, not the loose defaults: a wider margin leaves out more pixels
    narrow = fit(
        image, scene.camera, scene.geometry, model="phong", clip=ClipPolicy(0.95, 0, "dropped")
    ).data["metrics"]
    wide = fit(
        image, scene.camera, scene.geometry, model="phong", clip=ClipPolicy(0.95, 4, "dropped")
    ).data["metrics"]
    assert wide["pixels_excluded"] > narrow["pixels_excluded"]


def test_the_report_and_the_benchmark_take_the_fits_policy():
    from photofit.bench import case
    from photofit.report import build

    assert build.CLIP_MARGIN_PX == case.CLIP_MARGIN_PX == DEFAULT_CLIP.margin_px == 2
    assert build.DEFAULT_SATURATION == DEFAULT_CLIP.saturation == 0.95
    assert ClipPolicy.for_bit_depth(32).saturation is None
    assert ClipPolicy.for_bit_depth(16) == DEFAULT_CLIP
    assert DEFAULT_CLIP.known_mask() == ClipPolicy(0.95, 0, "dropped")


def test_the_policy_masks():
    stored = np.zeros((9, 9, 3))
    stored[4, 4, 1] = 0.96
    policy = ClipPolicy(0.95, 1)
    assert policy.clipped(stored).sum() == 1
    assert policy.grown(policy.clipped(stored)).sum() == 9
    assert not ClipPolicy(None).clipped(stored).any()


@pytest.mark.parametrize(
    "changes, name",
    [
        ({"saturation": 0}, "saturation"),
        ({"saturation": float("nan")}, "saturation"),
        ({"margin_px": 1.5}, "margin_px"),
        ({"margin_px": -1}, "margin_px"),
        ({"treatment": "ignored"}, "treatment"),
    ],
)
def test_a_bad_policy_names_the_argument(changes, name):
    with pytest.raises(PhotofitError, match=f"^{name}: "):
        ClipPolicy(**changes)
