"""Photometric stereo: per-pixel normals and albedo of any object from images under known lights."""
