"""Photometric calibration: tone curves (and, as they land, response, vignetting, colour)."""

from .tone import TONE_CURVES, decode, encode, srgb_decode, srgb_encode

__all__ = ["TONE_CURVES", "decode", "encode", "srgb_decode", "srgb_encode"]
