"""The one rule that decides which tone curve a fit undoes (``photofit fit`` and ``lights``).

1. a curve the user names (``srgb``, ``gamma`` with its exponent, ``linear``) is used as is;
   ``auto`` asks for the estimate even when a sidecar names a curve;
2. otherwise the sidecar's ``image.encoding`` (and ``image.gamma``), when there is a sidecar
   that says;
3. otherwise ``auto``: the exponent of a power law :math:`E = x^{1/\\gamma}` is estimated from
   the sphere itself (:func:`photofit.fit.lightset.fit_set` with ``fit_gamma``: the shading of
   a sphere is the notes' model in the linear values only under the right curve), shared by
   every image of a set, and stated in the result with its interval.

Machine-vision PNGs and TGAs are often linear and phone JPEGs are not, so no bit depth implies
a curve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import PhotofitError, check_choice
from ..lobes import family_basis

__all__ = [
    "TONE_CHOICES",
    "ToneChoice",
    "decide_tone_curve",
    "apply_tone_curve",
    "gamma_from_sphere",
    "sphere_tone",
    "set_tone",
    "stored_rss",
]

TONE_CHOICES = ("auto", "srgb", "gamma", "linear")
#: How far from 1 the power law left in sRGB-decoded values may be for sRGB to explain them.
SRGB_TOLERANCE = 0.005
#: How far apart (relative) the gammas of the whole disc and of its centre (N.V > 0.5) may be
#: for the estimate to be trusted (measured on exact-model 8-bit spheres: 0.02-1.1%).
CONSISTENCY = 0.03
#: Residuals of a first one-image fit beyond this many robust standard deviations are not the
#: sphere's (a stand, a clamp) and are left out of the tone tests (:func:`sphere_tone`).
OUTLIER_SIGMA = 5.0
ROUNDS = 3
#: The families a single image's tone checks compare beside Lambert (:func:`sphere_tone`): the
#: notes' Phong, as before the set rule compared every family (not re-measured on one image).
ONE_IMAGE_FAMILIES = ("phong",)


@dataclass(frozen=True)
class ToneChoice:
    """The curve to undo: ``curve`` in :data:`TONE_CHOICES`, its ``gamma``, and why."""

    curve: str
    gamma: float | None
    source: str

    @property
    def estimated(self):
        return self.curve == "auto"

    def describe(self, gamma=None, gamma_ci95=None):
        """One line for the output: the curve assumed (or found) and where it came from."""
        if self.curve == "auto" and gamma is not None:
            interval = (
                f" (95%: {gamma_ci95[0]:.3f} to {gamma_ci95[1]:.3f})"
                if gamma_ci95 is not None
                else ""
            )
            return f"tone curve: gamma {gamma:.3f}{interval}, {self.source}"
        if self.curve == "gamma":
            return f"tone curve: gamma {self.gamma:g}, {self.source}"
        return f"tone curve: {self.curve}, {self.source}"


def decide_tone_curve(requested=None, sidecar_image=None, gamma=None):
    """Which tone curve to undo (see the module docstring for the rule).

    Parameters
    ----------
    requested : {None, "auto", "srgb", "gamma", "linear"}
        What the user asked for (None: nothing).
    sidecar_image : dict, optional
        A sidecar's ``image`` block (``encoding``, optionally ``gamma``).
    gamma : float, optional
        The exponent for ``requested="gamma"`` (default 2.2).
    """
    if requested is not None:
        check_choice("tone_curve", requested, TONE_CHOICES)
    if gamma is not None and not (np.isfinite(gamma) and gamma > 0):
        raise PhotofitError(f"gamma: must be a finite number > 0, got {gamma}")
    if requested not in (None, "auto"):
        return ToneChoice(
            requested, (gamma or 2.2) if requested == "gamma" else None, "as requested"
        )
    if (
        requested is None
        and isinstance(sidecar_image, dict)
        and sidecar_image.get("encoding") in ("srgb", "gamma", "linear")
    ):
        encoding = sidecar_image["encoding"]
        value = sidecar_image.get("gamma", 2.2) if encoding == "gamma" else None
        if value is not None and not (isinstance(value, (int, float)) and value > 0):
            raise PhotofitError(f"sidecar image.gamma: must be a number > 0, got {value!r}")
        return ToneChoice(encoding, value, "the sidecar's image.encoding")
    return ToneChoice("auto", None, "estimated from the sphere (one gamma for all images)")


def apply_tone_curve(stored, choice):
    """Linear values of stored ones under a fixed choice (``auto`` leaves them encoded)."""
    from ..calibrate.tone import decode  # start-up cost: photofit.calibrate's package imports scipy

    if choice.curve in ("auto", "linear"):
        return stored
    return decode(stored, choice.curve, choice.gamma or 2.2).astype(np.float32)


def gamma_from_sphere(values, normals, view, used=None, model="auto", families=ONE_IMAGE_FAMILIES):
    """The tone curve's gamma from one image of a sphere, or from a set (``auto``'s estimate).

    Parameters
    ----------
    values : (P, 3) or (K, P, 3) array
        Stored (encoded) values at the sphere's pixels, in [0, 1].
    normals, view : (P, 3) arrays
    used : (P,) or (K, P) bool array, optional
        Pixels to use (default: those below 0.99 in every channel).
    model, families
        As :func:`~.lightset.fit_set`'s (default: Lambert and Phong compared).

    Returns
    -------
    dict
        ``gamma``, ``gamma_std``, ``gamma_ci95`` and the ``model`` the fit chose.
    """
    # start-up cost: the set solver's numba kernels, not needed for a fixed curve
    from .lightset import fit_set

    values = np.asarray(values, np.float32)
    if values.ndim == 2:
        values = values[None]
    if used is None:
        used = ~np.any(values >= 0.99, axis=2)
    used = np.asarray(used, bool).reshape(values.shape[:2])
    return _gamma_block(
        fit_set(values, used, normals, view, model=model, fit_gamma=True, families=families)
    )


def _gamma_block(fit):
    """:func:`gamma_from_sphere`'s result from a :func:`~.lightset.fit_set` one."""
    half = 1.959964 * fit["gamma_std"]
    return {
        "gamma": fit["gamma"],
        "gamma_std": fit["gamma_std"],
        "gamma_ci95": [fit["gamma"] - half, fit["gamma"] + half],
        "model": fit["model"],
    }


def sphere_tone(choice, stored, camera, centre, radius, mask=None):
    r"""The curve a one-image sphere fit undoes under ``choice``: ``(curve, gamma, estimate)``.

    A named curve is returned as is (``estimate`` None). ``auto`` first asks whether the sRGB
    curve, the commonest, explains the sphere: its decoded values need no further power law
    (:func:`gamma_from_sphere` on them gives 1 within :data:`SRGB_TOLERANCE`, or three
    standard errors); then ``("srgb", None, estimate)``. Otherwise the power law's exponent is
    estimated on the stored values: ``("gamma", gamma, estimate)``. Measured on 8-bit 256^2
    spheres: sRGB files give 0.9997 +- 0.0008 and are taken as sRGB; gamma 2.2 files give
    0.977 there and then 2.1985 (1.0, 1.8, 2.4: within 0.3%). When the shading cannot fix a
    gamma, sRGB is assumed (``estimate`` None).

    The estimate is trusted only when the centre of the disc (:math:`N\cdot V > 0.5`) gives the
    same exponent within :data:`CONSISTENCY`: a shading the model misses (a rough plastic's
    coated diffuse falling off toward the limb, vignetting) is absorbed into the exponent, and
    by different amounts where the limb is in the data and where it is not (a Mitsuba GGX
    sphere, real-style sensor: 1.62 over the disc, 1.72 at its centre; the light then 4.8 deg
    off, 0.01 deg with sRGB). An estimate that is not trusted gives sRGB, ``estimate`` None.
    """
    # start-up cost: photofit.calibrate's package imports scipy, photofit.geometry the
    # sphere detection; `import photofit.fit` stays light
    from ..calibrate.tone import decode
    from ..geometry import sphere_surface

    if not choice.estimated:
        return choice.curve, choice.gamma or 2.2, None
    disc = sphere_surface(camera, centre, radius, mask, edge_margin_px=1.5)
    stored = disc.values(stored)
    try:
        kept, last = _sphere_pixels(stored, disc)
        srgb = gamma_from_sphere(decode(stored, "srgb"), disc.normals, disc.view, used=kept)
        if abs(srgb["gamma"] - 1.0) <= max(SRGB_TOLERANCE, 3 * srgb["gamma_std"]):
            return "srgb", 2.2, {**srgb, "curve": "srgb"}
        estimate = (
            _gamma_block(last)
            if last is not None
            else gamma_from_sphere(stored, disc.normals, disc.view, used=kept)
        )
        centre = kept & (np.sum(disc.normals * disc.view, 1) > 0.5)
        inner = gamma_from_sphere(stored, disc.normals, disc.view, used=centre)
    except PhotofitError:
        return "srgb", 2.2, None
    if not (np.isfinite(estimate["gamma"]) and np.all(np.isfinite(estimate["gamma_ci95"]))):
        return "srgb", 2.2, None
    if not abs(inner["gamma"] / estimate["gamma"] - 1.0) <= CONSISTENCY:
        return "srgb", 2.2, None
    return "gamma", float(estimate["gamma"]), {**estimate, "curve": "gamma"}


def _sphere_pixels(stored, disc):
    r"""The disc's pixels that are the sphere's: not clipped, and not far off a first fit.

    One image cannot show a stand or a clamp in front of the sphere by consistency (as a set
    does, :func:`photofit.fit.lightset.fit_set`'s ``reject_pixels``), but it misses a first
    fit (the power law on the stored values, Huber-weighted) by more than the noise: pixels
    whose residual exceeds :data:`OUTLIER_SIGMA` robust standard deviations
    (:math:`s = 1.4826\,\mathrm{median}|r|`) are left out, grown by 2 px (an occluder's edge
    pixels are part covered), before the tone tests. Returns the pixels kept, and the fit on
    them when the last round left them as they were (else None).
    """
    # start-up cost: SciPy's ndimage and the set solver's numba kernels
    from scipy import ndimage

    from .lightset import fit_set, set_residuals  # start-up cost: the numba kernels

    used = ~np.any(stored >= 0.99, axis=-1)
    kept = used
    for _ in range(ROUNDS):
        first = fit_set(
            stored[None],
            kept[None],
            disc.normals,
            disc.view,
            fit_gamma=True,
            families=ONE_IMAGE_FAMILIES,
        )
        residual = set_residuals(stored, disc.normals, disc.view, first)[0]
        scale = 1.4826 * np.median(residual[kept]) + 1e-12
        far = used & (residual > OUTLIER_SIGMA * scale)
        image = np.zeros(disc.shape, bool)
        image.ravel()[disc.pixels[far]] = True
        far = ndimage.binary_dilation(image, iterations=2).ravel()[disc.pixels]
        if np.array_equal(used & ~far, kept):
            return kept, first  # the last fit is on the pixels kept: the gamma estimate's
        kept = used & ~far
    return kept, None


def set_tone(choice, stored, used, normals, view, jobs=None):
    r"""The curve a light set's joint fit undoes under ``choice``: sRGB or the power law.

    A named curve is returned as is. ``auto`` fits both curves with every family (the joint
    fit's "auto"): the power law :math:`E = m^{1/\gamma}` on the stored values, and the model
    on the sRGB-decoded ones, and compares them by BIC in the stored values,
    :math:`n \ln(\mathrm{RSS}/n) + k \ln n` with :math:`\mathrm{RSS} = \sum (E - f(m))^2`
    over the pixels both fits light and keep (:func:`stored_rss`; f the curve, the power law
    one parameter more). sRGB when its BIC is the lower. Otherwise ``auto`` is kept (the
    joint fit estimates the gamma) when the family the power law chose gives the same exponent
    at the disc's centre (:math:`N\cdot V > 0.5`) within :data:`CONSISTENCY`; else sRGB is
    assumed. The checks run on every fourth sampled pixel.

    The residuals, not the exponent left after sRGB, decide: a microfacet family's rough-coated
    diffuse falls off toward the limb as a tone curve would, so the exponent left is not 1 on
    an sRGB set (Mitsuba GGX 8-bit sRGB with a black level: 1.0053, tolerance 0.005) and near 1
    on a power law's (gamma 2.2: 1.0124); the stored values' BIC separates them by 890 and
    17,100. Measured (12 images, 8-bit, BIC of sRGB minus the power law's): sRGB sets -890
    (Mitsuba GGX, black level 0.02), -9,800 (exact glossy), -12,100 (matte), -29,300 (Mitsuba
    GGX); gamma 2.2 sets +17,100 (Mitsuba GGX), +6,700 (glossy), +3,600 (matte); gamma 1.8
    +62,700; a linear 16-bit set with a stand +40,200. The consistency check runs the power
    law's family at the centre: there "auto" may pick another (the stand set: Phong over the
    disc, 0.989, Beckmann at the centre, 1.060, and sRGB was assumed, lights 1.69 deg off).

    Parameters
    ----------
    choice : ToneChoice
    stored : (K, P, 3) array
        Stored (encoded) values of the sampled sphere pixels.
    used : (K, P) bool array
    normals, view : (P, 3) arrays

    Returns
    -------
    ToneChoice
    """
    # start-up cost: photofit.calibrate's package imports scipy, fit.lightset the set
    # solver's numba kernels
    from ..calibrate.tone import decode
    from .lightset import fit_set

    if not choice.estimated:
        return choice
    step = slice(None, None, 4) if stored.shape[1] >= 4000 else slice(None)
    stored = np.asarray(stored, np.float32)[:, step]
    used, normals, view = np.asarray(used)[:, step], normals[step], view[step]
    try:
        power = fit_set(stored, used, normals, view, fit_gamma=True, jobs=jobs)
        srgb = fit_set(decode(stored, "srgb").astype(np.float32), used, normals, view, jobs=jobs)
        keep = used & ~(power["rejected"] | srgb["rejected"])[None, :]
        keep &= np.einsum("pi,ki->kp", normals, power["lights"]) > 0.05
        rss_power = stored_rss(stored, keep, normals, view, power)
        rss_srgb = stored_rss(stored, keep, normals, view, srgb, curve="srgb")
        n = 3 * int(keep.sum())
        excess = n * np.log(rss_srgb / rss_power) - np.log(n)  # sRGB's BIC less the power law's
        if excess <= 0:
            return ToneChoice(
                "srgb",
                None,
                f"sRGB: it explains the sphere's shading better than a power law (residual "
                f"{rss_srgb / rss_power:.3f} of gamma {power['gamma']:.3f}'s)",
            )
        inner = fit_set(
            stored,
            used & (np.sum(normals * view, axis=1) > 0.5)[None, :],
            normals,
            view,
            model=power["model"],
            fit_gamma=True,
            jobs=jobs,
        )
    except PhotofitError:
        return ToneChoice("srgb", None, "sRGB assumed (the sphere's shading could not fix a curve)")
    whole = power["gamma"]
    if abs(inner["gamma"] / whole - 1.0) <= CONSISTENCY:
        return choice
    return ToneChoice(
        "srgb",
        None,
        f"sRGB assumed (the sphere's shading gives no one gamma: "
        f"{whole:.3f} over the disc, {inner['gamma']:.3f} at its centre)",
    )


def stored_rss(
    stored: np.ndarray,
    keep: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    fit: dict,
    curve: str | None = None,
) -> float:
    r"""The squared residual of a set fit in the stored values, :math:`\sum (E - f(m))^2`.

    ``fit`` is :func:`~.lightset.fit_set`'s; m its model in linear values (the family's lobes
    at its lights, :math:`m = I_k(\rho\, d + \sigma\, s) + \alpha`) and f the power law
    :math:`m^{1/\gamma}` of a fitted gamma, or the named ``curve`` (``"srgb"``) of a fit to
    values decoded by it; summed over ``keep`` ((K, P) bool) and the channels.
    """
    from ..calibrate.tone import encode  # start-up cost: photofit.calibrate imports scipy

    total = 0.0
    for k in range(len(stored)):
        diffuse, lobe = family_basis(
            fit["model"], fit["lights"][k], normals, view, float(fit["shininess"])
        )
        m = fit["intensities"][k] * fit["rho"] * diffuse[:, None] + fit["alpha"]
        if lobe is not None:
            m = m + fit["intensities"][k] * fit["sigma"] * lobe[:, None]
        m = np.clip(m, 1e-9, None)
        encoded = encode(m, curve) if curve is not None else m ** (1.0 / fit["gamma"])
        total += float(np.sum((stored[k] - encoded)[keep[k]] ** 2))
    return total
