"""The one rule that decides which tone curve a fit undoes (``photofit fit`` and ``lights``).

1. a curve the user names (``srgb``, ``gamma`` with its exponent, ``linear``) is used as is;
   ``auto`` asks for the estimate even when a sidecar names a curve;
2. otherwise the sidecar's ``image.encoding`` (and ``image.gamma``), when there is a sidecar
   that says;
3. otherwise ``auto``: sRGB or a power law :math:`E = x^{1/\\gamma}` whose exponent is
   estimated from the sphere itself (:func:`photofit.fit.lightset.fit_set` with
   ``fit_gamma``: the shading of a sphere is the notes' model in the linear values only under
   the right curve), whichever explains the stored values better (:func:`compare_curves`, the
   same rule for a set, :func:`set_tone`, and one image, :func:`sphere_tone`); a gamma is
   shared by every image of a set and stated in the result with its interval.

Machine-vision PNGs and TGAs are often linear and phone JPEGs are not, so no bit depth implies
a curve.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import PhotofitError, check_choice
from ..lobes import family_basis

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from numpy.typing import ArrayLike

    from ..raster.fragments import ImageCamera

__all__ = [
    "TONE_CHOICES",
    "ToneChoice",
    "decide_tone_curve",
    "apply_tone_curve",
    "gamma_from_sphere",
    "sphere_tone",
    "set_tone",
    "compare_curves",
    "stored_rss",
]

TONE_CHOICES = ("auto", "srgb", "gamma", "linear")
#: How far apart (relative) the gammas of the whole disc and of its centre (N.V > 0.5) may be
#: for the estimate to be trusted (measured on exact-model 8-bit spheres: 0.02-1.1%).
CONSISTENCY = 0.03
#: Residuals of a first one-image fit beyond this many robust standard deviations are not the
#: sphere's (a stand, a clamp) and are left out of the tone tests (:func:`sphere_tone`).
OUTLIER_SIGMA = 5.0
ROUNDS = 3
#: The most images of a set the tone rule fits (:func:`set_tone`), evenly picked: on a Mitsuba
#: GGX set of 96 lights (8-bit gamma 2.2 and sRGB, 16-bit linear) 12 of them decide as all 96
#: do, at 0.41x the CPU (gamma 2.2: 2.43 s against 5.91; sRGB: 1.35 against 3.25).
TONE_IMAGES = 12
#: The families the first fits of a single image compare beside Lambert, those that find the
#: pixels that are not the sphere's (:func:`_sphere_pixels`): the notes' Phong.
ONE_IMAGE_FAMILIES = ("phong",)


@dataclass(frozen=True)
class ToneChoice:
    """The curve to undo: ``curve`` in :data:`TONE_CHOICES`, its ``gamma``, and why."""

    curve: str
    gamma: float | None
    source: str

    @property
    def estimated(self) -> bool:
        return self.curve == "auto"

    def describe(
        self, gamma: float | None = None, gamma_ci95: Sequence[float] | None = None
    ) -> str:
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


def decide_tone_curve(
    requested: str | None = None,
    sidecar_image: dict[str, Any] | None = None,
    gamma: float | None = None,
) -> ToneChoice:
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


def apply_tone_curve(stored: np.ndarray, choice: ToneChoice) -> np.ndarray:
    """Linear values of stored ones under a fixed choice (``auto`` leaves them encoded)."""
    from ..calibrate.tone import decode  # start-up cost: photofit.calibrate's package imports scipy

    if choice.curve in ("auto", "linear"):
        return stored
    return decode(stored, choice.curve, choice.gamma or 2.2).astype(np.float32)


def gamma_from_sphere(
    values: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    used: np.ndarray | None = None,
    model: str = "auto",
    families: Sequence[str] | None = ONE_IMAGE_FAMILIES,
) -> dict[str, Any]:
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


def sphere_tone(
    choice: ToneChoice,
    stored: np.ndarray,
    camera: ImageCamera,
    centre: ArrayLike,
    radius: float,
    mask: ArrayLike | None = None,
) -> tuple[str, float, dict[str, Any] | None]:
    r"""The curve a one-image sphere fit undoes under ``choice``: ``(curve, gamma, estimate)``.

    A named curve is returned as is (``estimate`` None). ``auto`` runs the light sets' rule
    (:func:`compare_curves`, as :func:`set_tone`) on the one image: the power law
    :math:`E = m^{1/\gamma}` fitted on the stored values and the model on the sRGB-decoded
    ones, every family each, compared by BIC in the stored values; the power law's gamma is
    kept when its family gives the same exponent at the disc's centre within
    :data:`CONSISTENCY`. It runs on every fourth pixel of the disc that is the sphere's
    (:func:`_sphere_pixels`: not clipped, not an occluder), as the set rule does.

    ``estimate`` says what was found: ``curve`` (``"srgb"`` or ``"gamma"``), the power law's
    ``gamma``, ``gamma_std``, ``gamma_ci95`` and ``model``, ``rule`` (why, with the numbers),
    ``bic_excess`` (sRGB's BIC less the power law's) and ``assumed`` (True when sRGB is
    assumed because the power law's gamma is not one over the disc); None when the shading
    could not fix a curve (a fit failed), sRGB then assumed.

    The rule before this one (sRGB when its decoded values leave a power law of 1 within
    0.005, else the notes' Phong family's gamma) read an 8-bit sRGB Mitsuba GGX photograph
    (alpha 0.1, light 58 deg from the view) as gamma 1.835, its light 1.56 deg off; this rule
    finds sRGB (residual 0.36 of the power law's) and the light within 0.006 deg. Measured on
    36 Mitsuba spheres (256 px; diffuse, GGX alpha 0.1 and Beckmann alpha 0.2 rough plastic;
    lights 37 and 58 deg from the view; sRGB, gamma 2.2 and linear; 8 and 16 bits; shot and
    read noise): every curve found, gammas within 1.2%, lights within 0.064 deg; the rule
    before missed 20 of the 24 rough plastics (linear files as sRGB: up to 6.6 deg), at 1.16x
    this rule's CPU. The gamma and its interval are those of the quarter of the pixels the
    test fits (a fit on all of them with the family chosen is not better: on a 192 px GGX
    sphere it found a worse optimum, gamma 2.163 and the light 0.13 deg off, against 2.201).
    """
    # start-up cost: photofit.geometry the sphere detection; `import photofit.fit` stays light
    from ..geometry import sphere_surface

    if not choice.estimated:
        return choice.curve, choice.gamma or 2.2, None
    disc = sphere_surface(camera, centre, radius, mask, edge_margin_px=1.5)
    stored = np.asarray(disc.values(stored), np.float32)
    step = slice(None, None, 4) if len(stored) >= 4000 else slice(None)
    try:
        kept = _sphere_pixels(stored, disc)
        decided, power = compare_curves(
            choice, stored[None, step], kept[None, step], disc.normals[step], disc.view[step]
        )
    except PhotofitError:
        return "srgb", 2.2, None
    estimate = {
        **_gamma_block(power),
        "curve": "gamma" if decided.estimated else "srgb",
        "rule": decided.source,
        "bic_excess": power["tone_bic_excess"],
        "assumed": not decided.estimated and power["tone_bic_excess"] > 0,
    }
    if not decided.estimated:
        return "srgb", 2.2, estimate
    if not (np.isfinite(estimate["gamma"]) and np.all(np.isfinite(estimate["gamma_ci95"]))):
        return "srgb", 2.2, None
    estimate["rule"] = (
        f"gamma estimated from the sphere's shading (the power law's BIC in the stored values "
        f"{power['tone_bic_excess']:.0f} below sRGB's; {power['tone_inner_gamma']:.3f} at the "
        "disc's centre)"
    )
    return "gamma", float(estimate["gamma"]), estimate


def _sphere_pixels(stored, disc):
    r"""The disc's pixels that are the sphere's: not clipped, and not far off a first fit.

    One image cannot show a stand or a clamp in front of the sphere by consistency (as a set
    does, :func:`photofit.fit.lightset.fit_set`'s ``reject_pixels``), but it misses a first
    fit (the power law on the stored values, Huber-weighted) by more than the noise: pixels
    whose residual exceeds :data:`OUTLIER_SIGMA` robust standard deviations
    (:math:`s = 1.4826\,\mathrm{median}|r|`) are left out, grown by 2 px (an occluder's edge
    pixels are part covered), before the tone tests. Returns the pixels kept.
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
            return kept
        kept = used & ~far
    return kept


def set_tone(
    choice: ToneChoice,
    stored: np.ndarray,
    used: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    jobs: int | None = None,
) -> ToneChoice:
    r"""The curve a light set's joint fit undoes under ``choice``: sRGB or the power law.

    A named curve is returned as is. ``auto`` fits both curves with every family (the joint
    fit's "auto"): the power law :math:`E = m^{1/\gamma}` on the stored values, and the model
    on the sRGB-decoded ones, and compares them by BIC in the stored values,
    :math:`n \ln(\mathrm{RSS}/n) + k \ln n` with :math:`\mathrm{RSS} = \sum (E - f(m))^2`
    over the pixels both fits light and keep (:func:`stored_rss`; f the curve, the power law
    one parameter more), on at most :data:`TONE_IMAGES` images of the set, evenly picked.
    sRGB when its BIC is the lower. Otherwise ``auto`` is kept (the joint fit estimates the
    gamma) when the family the power law chose gives the same exponent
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
    if not choice.estimated:
        return choice
    images: slice | np.ndarray = slice(None)
    if len(stored) > TONE_IMAGES:  # the curve is the set's: 12 images show it (module note)
        images = np.unique(np.linspace(0, len(stored) - 1, TONE_IMAGES).round().astype(int))
    step = slice(None, None, 4) if stored.shape[1] >= 4000 else slice(None)
    stored = np.asarray(stored, np.float32)[images, step]
    used, normals, view = np.asarray(used)[images, step], normals[step], view[step]
    try:
        decided, _ = compare_curves(choice, stored, used, normals, view, jobs=jobs)
    except PhotofitError:
        return ToneChoice("srgb", None, "sRGB assumed (the sphere's shading could not fix a curve)")
    return decided


def compare_curves(
    choice: ToneChoice,
    stored: np.ndarray,
    used: np.ndarray,
    normals: np.ndarray,
    view: np.ndarray,
    jobs: int | None = None,
    families: Sequence[str] | None = None,
) -> tuple[ToneChoice, dict[str, Any]]:
    r""":func:`set_tone`'s rule on the pixels given: ``(ToneChoice, power law fit)``.

    The power law's fit (:func:`~.lightset.fit_set` with ``fit_gamma``, every family or
    ``families``) is returned for its gamma; the choice is ``choice`` itself when the gamma is
    kept, else sRGB with the reason. Raises :class:`PhotofitError` when a fit fails.
    """
    # start-up cost: photofit.calibrate's package imports scipy, fit.lightset the set
    # solver's numba kernels
    from ..calibrate.tone import decode
    from .lightset import fit_set

    power = fit_set(stored, used, normals, view, fit_gamma=True, jobs=jobs, families=families)
    srgb = fit_set(
        decode(stored, "srgb").astype(np.float32),
        used,
        normals,
        view,
        jobs=jobs,
        families=families,
    )
    keep = used & ~(power["rejected"] | srgb["rejected"])[None, :]
    keep &= np.einsum("pi,ki->kp", normals, power["lights"]) > 0.05
    rss_power = stored_rss(stored, keep, normals, view, power)
    rss_srgb = stored_rss(stored, keep, normals, view, srgb, curve="srgb")
    n = 3 * int(keep.sum())
    excess = n * np.log(rss_srgb / rss_power) - np.log(n)  # sRGB's BIC less the power law's
    power["tone_bic_excess"] = float(excess)
    if excess <= 0:
        return ToneChoice(
            "srgb",
            None,
            f"sRGB: it explains the sphere's shading better than a power law (residual "
            f"{rss_srgb / rss_power:.3f} of gamma {power['gamma']:.3f}'s)",
        ), power
    inner = fit_set(
        stored,
        used & (np.sum(normals * view, axis=1) > 0.5)[None, :],
        normals,
        view,
        model=power["model"],
        fit_gamma=True,
        jobs=jobs,
    )
    whole = power["gamma"]
    power["tone_inner_gamma"] = float(inner["gamma"])
    if abs(inner["gamma"] / whole - 1.0) <= CONSISTENCY:
        return choice, power
    return ToneChoice(
        "srgb",
        None,
        f"sRGB assumed (the sphere's shading gives no one gamma: "
        f"{whole:.3f} over the disc, {inner['gamma']:.3f} at its centre)",
    ), power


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
