"""``photofit fit``'s printed summary of a single image's fit (:mod:`cli.fit`)."""

from __future__ import annotations

__all__ = ["CONE_MEANINGFUL_DEG"]

#: A 95% cone wider than this says nothing of the direction (it is printed as such).
CONE_MEANINGFUL_DEG = 90.0


def _light_interval(light, structured=False):
    """The light's interval for the summary: its standard error and 95% cone, with the part
    the pixel noise explains when the misfit term dominates (over 3x), and no number past
    :data:`CONE_MEANINGFUL_DEG` (the misfit term grows with the residuals over the noise floor
    measured in the image: on a nearly noise-free image, an estimated normal map's errors make
    it hundreds of degrees while the light is within a degree or two)."""
    noise = light.get("cone95_noise_deg")
    cone = light["cone95_deg"]
    if not cone <= CONE_MEANINGFUL_DEG:
        text = f"95% cone over {CONE_MEANINGFUL_DEG:.0f}°: not a meaningful interval"
    else:
        text = f"± {light['angle_std_deg']:.2g}°, 95% cone {cone:.2g}°"
    if noise is not None and not cone <= 3 * noise:
        circle = light.get("cone95_geometry_deg")
        rest = "the misfit term" + (
            "" if circle is None else f" and the detected circle ({circle:.2g}° alone)"
        )
        text += f"; the pixel noise alone: {noise:.2g}°, the rest is {rest}" + (
            " (see the residuals' warning)" if structured else ""
        )
    return text


def _summary(result):
    data = result.data
    light = data["light"]
    c = data["coefficients"]
    structured = any(w.get("code") == "residuals_structured" for w in data.get("warnings", []))
    lines = [
        f"model {data['model']} (BIC), {data['metrics']['pixels_used']:,} pixels, "
        f"residual RMSE {data['metrics']['residual_rmse']:.2e}",
        "light direction "
        + ", ".join(f"{v:.4f}" for v in light["direction"])
        + f"  ({_light_interval(light, structured)})",
        "diffuse kd*C_s "
        + ", ".join(f"{v:.4f}" for v in data["diffuse_rgb"]["value"])
        + f" = kd {c['kd']:.4f} x surface colour "
        + ", ".join(f"{v:.3f}" for v in c["surface_colour"])
        + f" (C_s normalised: largest channel 1); ka {c['ka']:.4f}",
    ]
    if "sigma" in data.get("roughness", {}):  # Oren-Nayar: its slot holds 1/sigma
        r = data["roughness"]
        lines.append(
            f"roughness sigma {r['sigma']:.4f} (95%: "
            f"{r['ci95'][0]:.4f} to {r['ci95'][1]:.4f}; {r['diffuse']} diffuse, no highlight)"
        )
    elif "roughness" in data:  # a microfacet lobe: its slot holds 1/alpha, not a shininess
        r = data["roughness"]
        lines.append(
            f"ks {c['ks']:.4f} (the highlight's height)  alpha {r['alpha']:.4f} "
            f"(95%: {r['ci95'][0]:.4f} to {r['ci95'][1]:.4f}; {r['distribution']}, "
            f"{r['diffuse']} diffuse)"
        )
    elif "ks" in c:
        n = data["shininess"]
        lines.append(
            f"ks {c['ks']:.4f}  n {n['value']:.2f} (95%: {n['ci95'][0]:.2f} to {n['ci95'][1]:.2f})"
        )
    lines.append(f"scale: {c['scale']}")
    lines += [f"warning: {w['message']}" for w in data.get("warnings", [])]
    return "\n".join(lines)
