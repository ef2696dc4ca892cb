"""The joint light-set fit on photofit's own exact-model sets: no ambient light, highlights,
shot and read noise of a real camera (10,000 electrons at full scale, 3 e- read noise), 8- and
16-bit; against the same images fitted one by one."""

import functools

import numpy as np
import pytest

from photofit.bench.lights_accuracy import format_accuracy_table
from photofit.fit import fit_surface
from photofit.fit.chrome import chrome_blob
from photofit.fit.joint import fit_known_lights
from photofit.fit.lights import angle_errors_deg
from photofit.fit.lightset import fit_set
from photofit.fit.tone_choice import TONE_IMAGES, decide_tone_curve, set_tone
from photofit.geometry import sphere_surface
from photofit.lobes import FAMILIES, family_mode
from photofit.model import Material
from photofit.synth.lightset import render_exact_set, spread_lights
from photofit.synth.sensor import Sensor

GLOSSY = Material(kd=0.7, ka=0.0, ks=0.5, shininess=40, surface_colour=[0.9, 0.7, 0.5])
MATTE = Material(kd=0.7, ka=0.0, ks=0.0, surface_colour=[0.9, 0.7, 0.5])
MICROFACET_MODES = tuple(family_mode(name) for name in ("ggx", "beckmann", "ggx-lambert"))


def camera_set(
    count,
    material,
    bits=16,
    tone="linear",
    gamma=2.2,
    size=112,
    seed=3,
    exposure=0.6,
    projection="orthographic",
):
    directions, intensities = spread_lights(count, seed=1)
    sensor = Sensor(
        exposure=exposure,
        full_well=10000,
        read_noise=3,
        bit_depth=bits,
        tone_curve=tone,
        gamma=gamma,
    )
    images, camera, centre, radius, mask = render_exact_set(
        directions,
        intensities,
        material,
        sensor,
        size=(size, size),
        seed=seed,
        projection=projection,
    )
    surface = sphere_surface(camera, centre, radius, mask, edge_margin_px=1.5)
    values = np.stack([surface.values(i) for i in images]).astype(np.float32) / (2**bits - 1)
    return values, ~np.any(values >= 0.99, axis=2), surface, directions, intensities


def one_by_one(values, used, surface, gamma, images=None):
    linear = np.power(values.astype(np.float64), gamma)
    return np.array(
        [
            fit_surface(linear[k], surface.normals, surface.view, used[k]).data["light"][
                "direction"
            ]
            for k in images or range(len(values))
        ]
    )


@pytest.mark.parametrize(
    "count, material, bits, tone, model, projection",
    [
        (12, GLOSSY, 16, "linear", "phong", "orthographic"),
        # the others slow (make test runs them): 4.1, 4.8, 4.6, 3.9 CPU-s measured
        pytest.param(12, GLOSSY, 16, "linear", "phong", "perspective", marks=pytest.mark.slow),
        pytest.param(12, MATTE, 8, "gamma", "lambert", "orthographic", marks=pytest.mark.slow),
        pytest.param(96, GLOSSY, 8, "gamma", "phong", "orthographic", marks=pytest.mark.slow),
        pytest.param(96, MATTE, 16, "linear", "lambert", "orthographic", marks=pytest.mark.slow),
    ],
)
def test_joint_lights_meet_the_targets_and_beat_one_by_one(
    count, material, bits, tone, model, projection
):
    values, used, surface, truth, _ = camera_set(
        count, material, bits, tone, size=112 if count == 12 else 80, projection=projection
    )
    fit = fit_set(values, used, surface.normals, surface.view, fit_gamma=tone != "linear")
    errors = angle_errors_deg(fit["lights"], truth)
    some = list(range(0, count, count // 12))  # the baseline on 12 of the images
    alone = angle_errors_deg(one_by_one(values, used, surface, fit["gamma"], some), truth[some])
    # measured (112 px / 80 px sets): median 0.008-0.016 deg, max 0.02-0.04 deg
    assert np.median(errors) <= 0.05 and errors.max() <= 0.15, errors
    assert np.median(errors[some]) <= np.median(alone) * 1.05, (errors[some], alone)
    assert fit["model"] == model
    # the weights' noise model: the sensor's 10,000 e- full well (measured: b = 0.998e-4
    # orthographic, 1.008e-4 perspective; 8-bit, with the quantisation, 1.04-1.07e-4)
    assert fit["noise"]["shot"] == pytest.approx(1e-4, rel=0.03 if tone == "linear" else 0.2)
    # the intervals: the errors are of the size of the standard errors
    assert np.median(errors / fit["angle_std_deg"]) < 3.0
    # the single-image fit's 95% cone: between the radius of a round error (sqrt(5.991 / 2)
    # angle_std) and that of a flat one (1.96 angle_std)
    ratio = fit["cone95_deg"] / fit["angle_std_deg"]
    assert np.all((ratio > 1.7307) & (ratio < 1.9600)), ratio


def test_chrome_set_with_clipped_highlights_orthographic_and_perspective():
    chrome = Material(kd=0.0, ka=0.0, ks=1.0, shininess=1000)
    for projection in ("orthographic", "perspective"):
        values, used, surface, truth, _ = camera_set(
            12, chrome, exposure=3.0, projection=projection
        )
        found = [
            chrome_blob(values[k], surface.normals, surface.view, ~used[k])
            for k in range(len(values))
        ]
        assert all(intensity is None for _, intensity, _ in found)  # clipped: not measured
        errors = angle_errors_deg(np.array([d for d, _, _ in found]), truth)
        assert np.median(errors) <= 0.03 and errors.max() <= 0.1, errors  # measured 0.004


def test_chrome_intensity_is_the_peak_when_not_clipped():
    chrome = Material(kd=0.0, ka=0.0, ks=1.0, shininess=1000)
    values, used, surface, truth, intensities = camera_set(6, chrome, exposure=0.5)
    for k in range(6):
        _, intensity, _ = chrome_blob(values[k], surface.normals, surface.view, ~used[k])
        np.testing.assert_allclose(intensity.sum(), 0.5 * intensities[k].sum(), rtol=0.05)
    # one blob fit is enough for a direction and an intensity; none is refused in one line
    # (iterations=0 crashed on the fit that never ran)
    direction, intensity, pixels = chrome_blob(
        values[0], surface.normals, surface.view, ~used[0], iterations=1
    )
    assert pixels >= 8 and intensity is not None
    assert angle_errors_deg(direction[None], truth[:1])[0] < 0.01  # measured 0.0027 deg
    with pytest.raises(ValueError, match=r"^iterations: must be in \[1, inf\], got 0$"):
        chrome_blob(values[0], surface.normals, surface.view, ~used[0], iterations=0)


@pytest.mark.parametrize("gamma", [1.0, 1.8, 2.2, 2.4])
def test_tone_curve_from_the_sphere_on_eight_bit_sets(gamma):
    values, used, surface, truth, _ = camera_set(8, MATTE, 8, "gamma", gamma, size=96)
    fit = fit_set(values, used, surface.normals, surface.view, model="lambert", fit_gamma=True)
    assert fit["gamma"] == pytest.approx(gamma, rel=0.02)  # measured within 0.1%
    assert 0 < fit["gamma_std"] < 0.01 * gamma


def test_known_lights_material_and_the_same_result_for_any_thread_count():
    values, used, surface, truth, intensities = camera_set(12, GLOSSY, size=96)
    one = fit_known_lights(
        values, surface.normals, surface.view, truth, intensities, used=used, jobs=1
    )
    two = fit_known_lights(
        values, surface.normals, surface.view, truth, intensities, used=used, jobs=2
    )
    assert one["model"] == "phong"
    for key in ("diffuse_rgb", "specular_rgb", "ambient_rgb", "shininess"):
        assert one[key]["value"] == two[key]["value"]
    albedo = 0.6 * 0.7 * np.array([0.9, 0.7, 0.5])  # exposure x kd x C_s
    np.testing.assert_allclose(one["diffuse_rgb"]["value"], albedo, rtol=2e-3)
    np.testing.assert_allclose(one["specular_rgb"]["value"], 0.6 * 0.5, rtol=5e-3)
    assert one["shininess"]["value"] == pytest.approx(40, rel=5e-3)
    low, high = one["shininess"]["ci95"]
    assert low < one["shininess"]["value"] < high


def test_the_kernels_a_set_fit_runs_are_loaded_ahead_of_it():
    # photofit lights / fit DIR load them in a thread while the images are decoded
    from photofit.fit.lightset_kernels import _LOBE_KERNELS
    from photofit.fit.lightset_solve import load_kernels, model_names

    assert model_names("auto") == ("lambert", "phong", "ggx", "beckmann", "gltf", "oren-nayar")
    assert model_names("auto", families=("phong",)) == ("lambert", "phong")
    assert model_names("blinn") == ("blinn",)
    load_kernels(model_names("auto"))
    for name in model_names("auto"):
        assert _LOBE_KERNELS.family(family_mode(name))._joint_sums.signatures, name


def test_bad_arguments_are_named():
    from photofit import PhotofitError

    values, used, surface, truth, intensities = camera_set(2, MATTE, size=48)
    with pytest.raises(PhotofitError, match="values: no images"):
        fit_set(values[:0], used[:0], surface.normals, surface.view)
    with pytest.raises(PhotofitError, match="give both or neither"):
        fit_set(values, used, surface.normals, surface.view, lights=truth)
    with pytest.raises(PhotofitError, match="model: unknown value"):
        fit_set(values, used, surface.normals, surface.view, model="cook")


@functools.cache
def mitsuba_ggx_render():
    """Mitsuba 3 GGX rough plastic (alpha 0.1) under 12 lights, 128 px: images and surface."""
    pytest.importorskip("mitsuba")
    from photofit.synth.mitsuba_render import render_mitsuba_light_set

    directions, _ = spread_lights(12, seed=1)
    bsdf = {
        "type": "roughplastic",
        "distribution": "ggx",
        "alpha": 0.1,
        "diffuse_reflectance": [0.6, 0.5, 0.4],
    }
    images, first, _ = render_mitsuba_light_set(bsdf, directions, size=128)
    surface = sphere_surface(
        first.camera,
        first.geometry["centre_camera"],
        first.geometry["radius"],
        first.mask,
        edge_margin_px=1.5,
    )
    return images, surface, directions


@pytest.mark.slow  # 5.9 CPU-s measured (make test-fast, -n 2)
def test_mitsuba_roughplastic_set_joint_meets_the_target_with_the_ggx_lobe():
    """A physically based sphere (Mitsuba 3 GGX rough plastic, alpha 0.1, 12 lights, shot and
    read noise, 16-bit): the set's model choice finds GGX among the registry's families and the
    joint fit meets the issue's target."""
    images, surface, directions = mitsuba_ggx_render()
    sensor = Sensor(exposure=0.5, full_well=10000, read_noise=3, bit_depth=16)
    rng = np.random.default_rng(0)
    values = np.stack([surface.values(sensor.capture(image, rng)) for image in images])
    values = values.astype(np.float32) / 65535
    used = ~np.any(values >= 0.99, axis=2)
    fit = fit_set(values, used, surface.normals, surface.view)
    errors = angle_errors_deg(fit["lights"], directions)
    alone = angle_errors_deg(one_by_one(values, used, surface, 1.0), directions)
    # measured: GGX chosen, alpha 0.1001; joint 0.0084 deg median / 0.0188 max (unweighted,
    # fit_set(weighted=False): 0.0127 / 0.0220), one by one (the single-image fitter's GGX)
    # 0.0125 / 0.0209. Before the registry's lobes were in the set kernel: Blinn, 0.41 / 0.58.
    # Noise-free the joint fit reads 0.0001 deg: the lobe is Mitsuba's, and what is left is the
    # noise, which the set's noise model weights (shot noise b = 1.015e-4 measured, 1e-4 true).
    assert fit["model"] == "ggx"
    assert fit["roughness"] == pytest.approx(0.1, rel=0.01)
    assert fit["noise"]["shot"] == pytest.approx(1e-4, rel=0.05)
    assert np.median(errors) <= 0.04 and errors.max() <= 0.07, errors
    assert np.median(errors) <= 0.9 * np.median(alone), (errors, alone)
    assert errors.max() <= 1.05 * alone.max(), (errors, alone)
    assert fit["pixels_rejected"] == 0
    assert np.all(fit["alpha"] >= 0) and np.all(fit["sigma"] >= 0)


@pytest.mark.slow  # a 12-light Mitsuba render and a set fit at a new index (its T table)
def test_mitsuba_ggx_set_of_a_low_index_coating_keeps_its_weaker_highlight():
    """Unknown lights on Mitsuba 3 GGX rough plastic, alpha 0.3, int_ior 1.33 given (F0 0.020,
    the highlight half as bright as at 1.49): the start's grid over alpha has its lowest
    residual at alpha 1 (a broad lobe taking up the Lambert start's misfit), the next at
    alpha 0.2; the fit starts from both and keeps the better."""
    pytest.importorskip("mitsuba")
    from photofit.coating import coating
    from photofit.synth.mitsuba_render import render_mitsuba_light_set

    directions, _ = spread_lights(12, seed=1)
    bsdf = {
        "type": "roughplastic",
        "distribution": "ggx",
        "alpha": 0.3,
        "int_ior": 1.33,
        "diffuse_reflectance": [0.6, 0.5, 0.4],
    }
    images, first, _ = render_mitsuba_light_set(bsdf, directions, size=128)
    surface = sphere_surface(
        first.camera,
        first.geometry["centre_camera"],
        first.geometry["radius"],
        first.mask,
        edge_margin_px=1.5,
    )
    sensor = Sensor(exposure=0.5, full_well=10000, read_noise=3, bit_depth=16)
    rng = np.random.default_rng(0)
    values = np.stack([surface.values(sensor.capture(image, rng)) for image in images])
    values = values.astype(np.float32) / 65535
    used = ~np.any(values >= 0.99, axis=2)
    with coating(1.33):
        fit = fit_set(values, used, surface.normals, surface.view)
    errors = angle_errors_deg(fit["lights"], directions)
    # measured: GGX, alpha 0.2980, 0.0243 / 0.0438 deg (median / max); from the lowest grid
    # point alone: GGX alpha 0.805, 0.1246 / 0.1481 deg
    assert fit["model"] == "ggx"
    assert fit["roughness"] == pytest.approx(0.3, rel=0.02)
    assert np.median(errors) <= 0.073 and errors.max() <= 0.13, errors


@pytest.mark.slow  # 8.2 CPU-s measured (make test-fast, -n 2)
def test_mitsuba_ggx_eight_bit_gamma_set_under_auto_finds_the_curve_and_the_lobe():
    """The same Mitsuba set in 8 bits with gamma 2.2 under ``--tone-curve auto``: the tone rule
    keeps the power law (its BIC in the stored values beats sRGB's), the joint fit compares
    every family with the gamma free and finds GGX and gamma 2.2 (under Lambert and Phong
    only, as before: Phong, gamma 1.805, lights 0.744 deg median)."""
    from photofit.fit.tone_choice import apply_tone_curve, decide_tone_curve, set_tone

    images, surface, directions = mitsuba_ggx_render()
    sensor = Sensor(
        exposure=0.5, full_well=10000, read_noise=3, bit_depth=8, tone_curve="gamma", gamma=2.2
    )
    rng = np.random.default_rng(0)
    values = np.stack([surface.values(sensor.capture(image, rng)) for image in images])
    values = values.astype(np.float32) / 255
    used = ~np.any(values >= 0.99, axis=2)
    choice = set_tone(decide_tone_curve(None, None), values, used, surface.normals, surface.view)
    assert choice.estimated, choice
    linear = apply_tone_curve(values, choice)
    fit = fit_set(linear, used, surface.normals, surface.view, fit_gamma=True)
    errors = angle_errors_deg(fit["lights"], directions)
    alone = angle_errors_deg(one_by_one(values, used, surface, fit["gamma"]), directions)
    # measured: GGX, gamma 2.2018 +- 0.0003, 0.0134 / 0.0247 deg (the same as --model ggx);
    # one by one at that gamma 0.0163 / 0.0267
    assert fit["model"] == "ggx"
    assert fit["gamma"] == pytest.approx(2.2, rel=0.005)
    assert np.median(errors) <= 0.04 and errors.max() <= 0.075, errors
    assert np.median(errors) <= np.median(alone), (errors, alone)


def test_the_set_tone_rule_decides_on_twelve_images_of_a_larger_set():
    """A set of more than :data:`TONE_IMAGES` images: the rule fits that many, evenly picked,
    and decides as on those alone (on Mitsuba GGX sets of 96 lights, as on all 96: 0.41x the
    CPU; on the bench's 96-image set 1.69 CPU s against 6.57)."""
    values, used, surface, _, _ = camera_set(20, GLOSSY, 8, "srgb", size=80)
    choice = set_tone(decide_tone_curve(None, None), values, used, surface.normals, surface.view)
    pick = np.unique(np.linspace(0, len(values) - 1, TONE_IMAGES).round().astype(int))
    alone = set_tone(
        decide_tone_curve(None, None), values[pick], used[pick], surface.normals, surface.view
    )
    assert choice == alone and choice.curve == "srgb", (choice, alone)


def test_gamma_from_one_image_for_the_single_image_fit():
    from photofit.fit.tone_choice import decide_tone_curve, gamma_from_sphere

    values, used, surface, _, _ = camera_set(1, GLOSSY, 8, "gamma", 1.8, size=96)
    found = gamma_from_sphere(values[0], surface.normals, surface.view)
    assert found["gamma"] == pytest.approx(1.8, rel=0.02)
    low, high = found["gamma_ci95"]
    assert low < found["gamma"] < high
    assert decide_tone_curve(None, {"encoding": "srgb"}).curve == "srgb"
    assert decide_tone_curve("auto", {"encoding": "srgb"}).curve == "auto"
    assert decide_tone_curve(None, None).estimated
    assert decide_tone_curve("gamma", None, 2.4).gamma == 2.4


@pytest.mark.parametrize("material, model", [(MATTE, "lambert"), (GLOSSY, "phong")])
def test_known_lights_give_non_negative_coefficients_and_the_simpler_model_on_matte(
    material, model
):
    # before the bounds, a matte set with known lights came out Phong with ks 2e-5, n 1.00
    # (the lobe at its floor) and could report a negative ambient; measured now: Lambert, and
    # the glossy set stays Phong
    values, used, surface, truth, intensities = camera_set(12, material, 16, size=96, seed=5)
    fit = fit_set(
        values, used, surface.normals, surface.view, lights=truth, intensities=intensities
    )
    assert fit["model"] == model
    for name in ("rho", "sigma", "alpha"):
        assert np.all(fit[name] >= 0), (name, fit[name])
    assert np.all(fit["intensities"] >= 0)


@pytest.mark.slow  # 8.7 CPU-s measured (make test-fast, -n 2)
def test_the_kernel_sphere_derivatives_are_those_of_its_residuals():
    """d(RSS)/dq by central differences against -2 sum J r from the kernel, every lobe (the
    microfacet ones' normal gradients are central differences of their values themselves)."""
    from photofit.camera import OrthographicCamera, PerspectiveCamera
    from photofit.fit.lightset_kernels import BLINN, LAMBERT, PHONG, joint_sums
    from photofit.fit.lightset_solve import _tangents
    from photofit.fit.sphere_refine import SphereModel
    from photofit.model import normalize

    rng = np.random.default_rng(0)
    for camera, centre, radius in (
        (OrthographicCamera(48, 48, 1.0, 1.0), [0.3, -0.7, -60], 19.0),
        (PerspectiveCamera.from_fov(48, 48, 30), [0.05, 0.02, -3], 0.4),
    ):
        surface = sphere_surface(camera, centre, radius, edge_margin_px=1.5)
        sphere = SphereModel(camera, centre, radius, surface.pixels)
        assert np.array_equal(sphere.normals(np.zeros(3)), surface.normals)
        lights = normalize(rng.normal(size=(3, 3)) * [0.4, 0.4, 0.2] + [0, 0, 1])
        t1, t2 = _tangents(lights)
        intensities = rng.uniform(0.5, 1, (3, 3))
        values = rng.uniform(0, 1, (3, len(surface.pixels), 3)).astype(np.float32)
        used = np.ones(values.shape[:2], bool)
        q0 = np.array([0.1, -0.2, 0.05])
        for mode in (LAMBERT, PHONG, BLINN, *MICROFACET_MODES):
            for encoded in (False, True):

                def sums(
                    q,
                    mode=mode,
                    encoded=encoded,
                    sphere=sphere,
                    data=(values, used),
                    view=surface.view,
                    light=(lights, t1, t2, intensities),
                ):
                    return joint_sums(
                        *data,
                        sphere.normals(q),
                        view,
                        *light,
                        np.array([0.7, 0.6, 0.5]),
                        np.full(3, 0.3),
                        np.log(20.0),
                        np.full(3, 0.02),
                        2.2,
                        encoded,
                        mode,
                        0.0,
                        sphere.jacobian(q),
                        True,
                    )

                gradient = sums(q0)[1][:, 16:19].sum(axis=0)
                # a step of 1e-5 px: the rough-coated diffuse is interpolated linearly in the
                # cosines (Mitsuba's table), and at 1e-4 px some pixels' differences span a node
                numeric = [
                    (sums(q0 + step)[3].sum() - sums(q0 - step)[3].sum()) / 2e-5
                    for step in np.eye(3) * 1e-5
                ]
                np.testing.assert_allclose(numeric, -2 * gradient, rtol=1e-6, atol=1e-6)


def test_the_kernel_gradient_of_every_family_is_that_of_its_residuals():
    """The light angles, rho and the shape slot: d(RSS) by central differences against
    -2 sum J r, for every family of the registry (the rough-coated diffuse depends on the
    slot too), linear and encoded values."""
    from photofit.camera import OrthographicCamera
    from photofit.fit.lightset_kernels import joint_sums
    from photofit.fit.lightset_solve import _tangents
    from photofit.model import normalize

    rng = np.random.default_rng(1)
    surface = sphere_surface(
        OrthographicCamera(40, 40, 1.0, 1.0), [0.2, -0.4, -60], 17.0, edge_margin_px=1.5
    )
    lights = normalize(rng.normal(size=(2, 3)) * [0.4, 0.4, 0.2] + [0, 0, 1])
    t1, t2 = _tangents(lights)
    intensities = rng.uniform(0.5, 1, (2, 3))
    values = rng.uniform(0, 1, (2, len(surface.pixels), 3)).astype(np.float32)
    used = np.ones(values.shape[:2], bool)
    rho, log12 = np.array([0.7, 0.6, 0.5]), np.log(12.0)
    for family in FAMILIES:
        for encoded in (False, True):

            def rss(lights=lights, rho=rho, log_n=log12, family=family, encoded=encoded):
                return joint_sums(
                    values,
                    used,
                    surface.normals,
                    surface.view,
                    lights,
                    t1,
                    t2,
                    intensities,
                    rho,
                    np.full(3, 0.3),
                    log_n,
                    np.full(3, 0.02),
                    2.2,
                    encoded,
                    family_mode(family),
                    0.0,
                    np.zeros((1, 3, 3)),
                    False,
                )[3].sum()

            gradient = joint_sums(
                values,
                used,
                surface.normals,
                surface.view,
                lights,
                t1,
                t2,
                intensities,
                rho,
                np.full(3, 0.3),
                np.log(12.0),
                np.full(3, 0.02),
                2.2,
                encoded,
                family_mode(family),
                0.0,
                np.zeros((1, 3, 3)),
                False,
            )[1].sum(axis=0)
            h = 1e-6
            numeric = []
            for t in (t1, t2):  # image 0's light moved along its tangents (image 1's too)
                numeric.append(
                    (rss(normalize(lights + h * t)) - rss(normalize(lights - h * t))) / (2 * h)
                )
            step = np.array([h, 0, 0])
            numeric.append((rss(rho=rho + step) - rss(rho=rho - step)) / (2 * h))
            numeric.append((rss(log_n=np.log(12.0) + h) - rss(log_n=np.log(12.0) - h)) / (2 * h))
            analytic = -2 * gradient[[0, 1, 5, 11]]
            np.testing.assert_allclose(
                numeric, analytic, rtol=1e-5, atol=1e-5, err_msg=f"{family} encoded={encoded}"
            )


@pytest.mark.parametrize(
    "count, material, bits, tone, size, projection",
    [
        (12, GLOSSY, 16, "linear", 112, "orthographic"),
        (12, MATTE, 16, "linear", 112, "perspective"),
        (96, MATTE, 8, "gamma", 80, "orthographic"),
    ],
)
def test_a_sphere_found_a_fraction_of_a_pixel_off_is_refined_by_the_set(
    count, material, bits, tone, size, projection
):
    """The sphere as found 0.3 px and 0.2 px off centre and 0.15 px small: the joint fit
    moves it back, and the lights come out as with the exact sphere."""
    from photofit.fit.sphere_refine import SphereModel

    directions, intensities = spread_lights(count, seed=1)
    sensor = Sensor(
        exposure=0.6, full_well=10000, read_noise=3, bit_depth=bits, tone_curve=tone, gamma=2.2
    )
    images, camera, centre, radius, mask = render_exact_set(
        directions, intensities, material, sensor, size=(size, size), seed=3, projection=projection
    )
    found = SphereModel(camera, centre, radius, np.zeros(0, np.int64)).sphere([0.3, -0.2, -0.15])
    surface = sphere_surface(camera, *found, edge_margin_px=1.5)
    values = np.stack([surface.values(i) for i in images]).astype(np.float32) / (2**bits - 1)
    used = ~np.any(values >= 0.99, axis=2)
    exact = SphereModel(camera, centre, radius, surface.pixels).normals(np.zeros(3))
    errors = {}
    for refine in (False, True):
        sphere = SphereModel(camera, *found, surface.pixels) if refine else None
        fit = fit_set(
            values, used, surface.normals, surface.view, fit_gamma=bits == 8, sphere=sphere
        )
        errors[refine] = angle_errors_deg(fit["lights"], directions)
    refined = SphereModel(camera, *found, surface.pixels).normals(fit["sphere"]["offset_px"])
    normal_error = np.degrees(np.arccos(np.clip(np.sum(refined * exact, axis=1), -1, 1)))
    before = np.degrees(np.arccos(np.clip(np.sum(surface.normals * exact, axis=1), -1, 1)))
    # measured: normals 0.2-0.4 deg off as found -> 0.002-0.01 deg median refined; lights
    # 0.25-0.6 deg median as found -> 0.01-0.02 deg refined
    assert np.median(normal_error) < 0.05 * np.median(before), (normal_error, before)
    assert np.median(errors[True]) <= 0.05 and errors[True].max() <= 0.15, errors[True]
    assert np.median(errors[False]) > 5 * np.median(errors[True]), errors
    assert not fit["sphere"]["at_bound"]
    assert np.all(fit["sphere"]["offset_std_px"] > 0)


@pytest.mark.parametrize(
    "curve, gamma", [("gamma", 1.0), ("gamma", 1.8), ("gamma", 2.2), ("gamma", 2.4), ("srgb", 2.2)]
)
def test_the_set_tone_rule_keeps_a_consistent_gamma_and_recognises_srgb(curve, gamma):
    """8-bit exact-model sets: a power law is left to the joint fit (its exponent is the same
    over the disc and at its centre), an sRGB set is taken as sRGB."""
    from photofit.fit.tone_choice import decide_tone_curve, set_tone

    values, used, surface, _, _ = camera_set(4, GLOSSY, 8, curve, gamma, size=80)
    choice = set_tone(decide_tone_curve(None, None), values, used, surface.normals, surface.view)
    if curve == "srgb":
        assert choice.curve == "srgb" and "explains" in choice.source, choice
    else:  # the exponent itself: test_tone_curve_from_the_sphere_on_eight_bit_sets
        assert choice.estimated, choice


def test_the_accuracy_table_pairs_joint_and_alone_seed_by_seed():
    """photofit bench lights --accuracy --seeds N: the means over seeds and the paired wins."""

    def row(seed, joint, alone):
        return {
            "images": 12, "sphere": "glossy", "bits": 16, "seed": seed, "gamma": 1.0,
            "model": "phong", "joint_median": joint, "joint_max": 2 * joint, "picked": 12,
            "picked_median": joint, "picked_max": 2 * joint, "alone_median": alone,
            "alone_max": 3 * alone,
        }  # fmt: skip

    table = format_accuracy_table([row(0, 0.010, 0.012), row(1, 0.011, 0.009)])
    # means 0.0105 / 0.0105 / 0.0105 and 0.0210 / 0.0315; the median wins on seed 0 only
    assert "| 12 | 12 | glossy | 16 | phong | 2 | 1.0000 | 0.0105 | 0.0105 | 0.0105 | 1/2 |" in (
        table
    )
    assert "| 0.0210 | 0.0210 | 0.0315 | 2/2 | 0.0220 |" in table
