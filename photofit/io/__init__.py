"""Files: images, materials and safe (atomic, never-overwriting) output."""

from .files import atomic_output, check_output_path
from .images import IMAGE_WRITE_SUFFIXES, read_image, write_image
from .material import load_material

__all__ = [
    "IMAGE_WRITE_SUFFIXES",
    "atomic_output",
    "check_output_path",
    "load_material",
    "read_image",
    "write_image",
]
