"""The notes' formulas against values worked by hand, broadcasting, and NaN/inf behaviour."""

import numpy as np
import pytest

from photofit import PhotofitError
from photofit.model import (
    Light,
    Material,
    ambient_intensity,
    diffuse_factor,
    diffuse_intensity,
    dot,
    lambert_colour,
    normalize,
    phong_colour,
    reflect,
    shade,
    specular_factor,
    specular_intensity,
)
from tests.conftest import HAND_TOLERANCE

S = np.sqrt(0.5)
Z = np.array([0.0, 0.0, 1.0])


def close(a, b, tol=HAND_TOLERANCE):
    np.testing.assert_allclose(a, b, rtol=0, atol=tol)


class TestHandWorked:
    def test_diffuse_45_degrees_is_one_over_root_two(self):
        close(diffuse_factor([0, S, S], Z), 1 / np.sqrt(2))

    def test_diffuse_90_degrees_is_zero_and_behind_is_clamped(self):
        close(diffuse_factor([1, 0, 0], Z), 0.0)
        close(diffuse_factor(-Z, Z), 0.0)

    def test_diffuse_60_degrees_is_half(self):
        close(diffuse_factor([np.sin(np.pi / 3), 0, 0.5], Z), 0.5)

    def test_reflection_mirrors_about_the_normal(self):
        close(reflect([0, 0.6, 0.8], Z), [0, -0.6, 0.8])
        close(reflect(Z, Z), Z)  # light along the normal comes straight back

    def test_specular_peak_when_reflection_meets_view(self):
        close(specular_factor([0, S, S], Z, [0, -S, S], 10), 1.0)

    def test_specular_cos_beta_to_the_n(self):
        # R = (0, -s, s), V = z: cos(beta) = s, n = 2 gives 1/2
        close(specular_factor([0, S, S], Z, Z, 2.0), 0.5)
        close(specular_factor([0, S, S], Z, Z, 7.5), S**7.5)

    def test_specular_is_zero_where_light_is_behind_the_surface(self):
        light = [0.0, 0.8, -0.6]  # L.N = -0.6; R = (0, -0.8, -0.6)
        view = [0.0, -0.8, -0.6]  # R.V = 1 would otherwise give a full highlight
        close(specular_factor(light, Z, view, 5), 0.0)
        close(specular_factor([1, 0, 0], Z, [-1, 0, 0], 5), 0.0)  # grazing, L.N = 0

    def test_notes_terms(self):
        close(diffuse_intensity(2.0, 0.5, [0, S, S], Z), 2.0 * 0.5 / np.sqrt(2))
        close(specular_intensity(2.0, 0.25, [0, S, S], Z, [0, -S, S], 30), 0.5)
        close(ambient_intensity(2.0, 0.1), 0.2)

    def test_lambert_colour(self):
        # C_s {kd cos(alpha) + ka} = (1, .5, .2) * (0.8 * 0.70710678 + 0.1)
        close(
            lambert_colour([1, 0.5, 0.2], 0.8, 0.1, [0, S, S], Z),
            [0.665685424949238, 0.332842712474619, 0.133137084989848],
        )

    def test_phong_colour_white_highlight(self):
        # Lambert part as above plus C_white * ks * 1
        close(
            phong_colour([1, 0.5, 0.2], 0.8, 0.1, 0.5, 10, [0, S, S], Z, [0, -S, S]),
            [1.165685424949238, 0.832842712474619, 0.633137084989848],
        )

    def test_surface_tinted_highlight_is_the_gouraud_formula(self):
        material = Material(
            kd=0.8,
            ka=0.1,
            ks=0.5,
            shininess=10,
            surface_colour=[1, 0.5, 0.2],
            specular_tint="surface",
        )
        close(
            shade(Z, [0, -S, S], material, Light(direction=[0, S, S])),
            [0.665685424949238 + 0.5, 0.332842712474619 + 0.25, 0.133137084989848 + 0.1],
        )

    def test_separate_light_colours(self):
        # I = I_a ka w + I_i kd (L.N) w + I_i ks (R.V)^n
        material = Material(kd=0.5, ka=0.2, ks=0.3, shininess=4, surface_colour=[0.5, 1, 1])
        light = Light(direction=[0, S, S], colour=[2, 1, 0], ambient=[0.5, 0.5, 0.5])
        expected = (
            np.array([0.5, 0.5, 0.5]) * 0.2 * [0.5, 1, 1]
            + np.array([2, 1, 0]) * 0.5 * S * [0.5, 1, 1]
            + np.array([2, 1, 0]) * 0.3 * 1.0
        )
        close(shade(Z, [0, -S, S], material, light), expected)

    def test_light_direction_is_normalised(self):
        close(Light(direction=[0, 3, 4]).direction, [0, 0.6, 0.8])


class TestBroadcasting:
    def test_image_of_normals_with_one_view_vector(self, rng):
        normals = normalize(rng.normal(size=(4, 5, 3)))
        material = Material(kd=0.7, ka=0.1, ks=0.4, shininess=12)
        light = Light(direction=[0.2, 0.3, 0.9])
        image = shade(normals, Z, material, light)
        assert image.shape == (4, 5, 3)
        for i, j in [(0, 0), (3, 4), (2, 1)]:
            close(image[i, j], shade(normals[i, j], Z, material, light))

    def test_per_pixel_view_vectors(self, rng):
        normals = normalize(rng.normal(size=(6, 3)))
        views = normalize(rng.normal(size=(6, 3)))
        factors = specular_factor([0, 0, 1.0], normals, views, 5.0)
        assert factors.shape == (6,)
        for k in range(6):
            close(factors[k], specular_factor([0, 0, 1.0], normals[k], views[k], 5.0))

    def test_array_coefficients_broadcast(self):
        kd = np.array([0.0, 0.5, 1.0])
        colours = lambert_colour([1, 1, 1], kd, 0.0, [0, 0, 1.0], np.tile(Z, (3, 1)))
        close(colours, np.repeat(kd[:, None], 3, axis=1))

    def test_float32_stays_float32(self, rng):
        normals = normalize(rng.normal(size=(10, 3))).astype(np.float32)
        image = shade(normals, Z.astype(np.float32), Material(ks=0.5), Light())
        assert image.dtype == np.float32
        reference = shade(normals.astype(np.float64), Z, Material(ks=0.5), Light())
        close(image, reference, tol=1e-6)

    def test_dot_and_normalize(self):
        close(dot([[1, 2, 3], [0, 0, 1]], [4, 5, 6]), [32, 6])
        close(normalize([[3, 0, 4]]), [[0.6, 0, 0.8]])


class TestNonFinite:
    def test_nan_normal_gives_nan_only_there(self):
        normals = np.array([[0, 0, np.nan], [0, 0, 1.0]])
        image = shade(normals, Z, Material(ks=0.3), Light())
        assert np.all(np.isnan(image[0]))
        assert np.all(np.isfinite(image[1]))

    def test_nan_propagates_through_each_term(self):
        assert np.isnan(diffuse_factor([np.nan, 0, 1], Z))
        assert np.isnan(specular_factor(Z, [np.nan, 0, 1], Z, 3))
        assert np.isnan(specular_factor(Z, Z, [0, np.nan, 1], 3))
        assert np.all(np.isnan(reflect([np.nan, 0, 1], Z)))

    def test_infinite_input_gives_no_exception_or_warning(self):
        # pytest runs with warnings as errors, so a RuntimeWarning would fail here
        value = specular_factor(Z, [np.inf, 0, 1], Z, 3)
        assert not np.isfinite(value) or value >= 0
        assert np.all(np.isnan(normalize([0.0, 0.0, 0.0])))


class TestValidation:
    @pytest.mark.parametrize(
        "field, value, message",
        [
            ("ks", -0.1, "ks"),
            ("kd", np.nan, "kd"),
            ("shininess", 0.5, "shininess"),
            ("shininess", 5000.0, "shininess"),
            ("specular_tint", "gold", "specular_tint"),
            ("surface_colour", [1.0, -1.0, 0.0], "surface_colour"),
        ],
    )
    def test_bad_material(self, field, value, message):
        with pytest.raises(PhotofitError, match=message):
            Material(**{field: value}).validate()

    def test_zero_light_direction(self):
        with pytest.raises(PhotofitError, match="light direction"):
            Light(direction=[0, 0, 0]).validate()

    def test_shade_validates(self):
        with pytest.raises(PhotofitError, match="ks"):
            shade(Z, Z, Material(ks=-1), Light())

    def test_notes_range_of_n_is_accepted(self):
        for n in (1, 200, 1000):
            Material(ks=0.5, shininess=n).validate()


class TestBlinnPhong:
    def test_half_vector_lobe_by_hand(self):
        from photofit.model import specular_factor

        # H = normalize(L + V) = normalize(0, s, s + 1); N.H = (s + 1)/sqrt(s^2 + (s + 1)^2)
        cos = (S + 1) / np.sqrt(S**2 + (S + 1) ** 2)
        close(specular_factor([0, S, S], Z, Z, 2.0, lobe="blinn"), cos**2)
        close(specular_factor([0, S, S], Z, [0, -S, S], 7.0, lobe="blinn"), 1.0)

    def test_zero_behind_the_light_and_unknown_lobe(self):
        from photofit.model import specular_factor

        close(specular_factor([0.0, 0.8, -0.6], Z, Z, 5, lobe="blinn"), 0.0)
        with pytest.raises(PhotofitError, match="lobe"):
            specular_factor(Z, Z, Z, 5, lobe="cook-torrance")
