"""pyrender as a second, independent renderer of the notes' model, and its own PBR shading.

* ``pyrender-phong`` draws with photofit's GLSL shaders (``glsl/notes_model.*``), which evaluate
  the notes' model per pixel (Phong), per vertex (Gouraud) or per face (flat), into a 32-bit float
  framebuffer: the values read back are linear and unclamped, like the scanline shader's.
  These shaders are the one deliberate second writing of the model's formulas; the tests check
  them against :mod:`photofit.model` pixel by pixel.
  They have the notes' Lambert and Phong lobes and Blinn-Phong (:data:`GLSL_LOBES`); a
  material with another registry lobe is drawn by photofit's scanline shader instead, and the
  capture's sidecar says which (``truth.shader``, :func:`shader_of`).
* ``pyrender-pbr`` draws with pyrender's own metallic-roughness shader: the honest
  model-mismatch case. That shader gamma-encodes its output with ``x ** (1 / 2.2)`` and clamps it
  to [0, 1]; the value returned here is decoded with ``x ** 2.2`` (so clipped highlights stay
  clipped), and :data:`PBR_OUTPUT_NOTE` says so in every sidecar.

  pyrender's ``mesh.frag`` takes the view vector toward the camera's *position*,
  ``v = normalize(cam_pos - frag_position)``, for every camera: under an orthographic camera
  (:func:`~photofit.synth.scene.framing_camera` puts its pose 3 radii from the centre) it would
  shade for a point eye, view vectors up to about 18 degrees off the parallel ones the camera
  (and the sidecar, and photofit's fit) has. For an orthographic camera the shader is therefore
  loaded with those three lines' ``normalize(cam_pos - frag_position)`` replaced by the camera's
  axis, the world direction toward the camera (the pose's third column;
  :func:`parallel_view_source`, which raises unless it made exactly three replacements, so a
  pyrender whose shader differs fails loudly rather than rendering the point eye). A
  perspective camera keeps pyrender's shader unchanged.

pyrender 0.1.45 renders to an 8-bit framebuffer; :class:`_FloatFramebufferRenderer` replaces the
two methods that allocate and read it, and nothing else. Both renderers draw with pyrender's
4x multisampling, so silhouette pixels are anti-aliased; the alpha channel returned is the
covered fraction of each pixel.
"""

from __future__ import annotations

import contextlib
import functools
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..calibrate.tone import decode
from ..errors import PhotofitError, check_choice
from .offscreen import offscreen_renderer, pyrender_scene

if TYPE_CHECKING:  # the annotations' types only (no import at run time)
    from ..mesh import TriangleMesh
    from ..model import Light, Material
    from ..raster.fragments import ImageCamera

__all__ = [
    "PBR_OUTPUT_NOTE",
    "GLSL_LOBES",
    "shader_of",
    "render_pyrender_phong",
    "render_pyrender_pbr",
    "pbr_material",
    "parallel_view_source",
]

GLSL_DIR = Path(__file__).with_name("glsl")

PBR_OUTPUT_NOTE = (
    "pyrender's metallic-roughness shader gamma-encodes (x^(1/2.2)) and clamps "
    "to [0, 1]; photofit decodes with x^2.2, so values above 1 are lost"
)

#: The view vector of pyrender's ``mesh.frag`` (toward the camera's position), once per light kind.
POINT_VIEW = "vec3 v = normalize(cam_pos - frag_position)"


def parallel_view_source(source: str, direction: ArrayLike) -> str:
    """pyrender's ``mesh.frag`` with the view vector ``direction`` (world space, toward the
    camera) in place of :data:`POINT_VIEW`'s ``normalize(cam_pos - frag_position)``.

    Raises
    ------
    PhotofitError
        Unless exactly three lines (directional, point and spot lights) were replaced.
    """
    count = source.count(POINT_VIEW)
    if count != 3:
        raise PhotofitError(
            f"pyrender's mesh.frag: {count} view-vector lines "
            f"'{POINT_VIEW}' where 3 were expected (pyrender version changed?)"
        )
    x, y, z = (float(c) for c in np.asarray(direction, float) / np.linalg.norm(direction))
    return source.replace(POINT_VIEW, f"vec3 v = vec3({x!r}, {y!r}, {z!r})")


@functools.cache
def _renderer_classes():
    """Build the pyrender subclasses lazily: importing pyrender needs the GL platform chosen."""
    from OpenGL import GL  # start-up cost: pyrender and OpenGL load only to render
    from pyrender.renderer import Renderer  # start-up cost: pyrender and OpenGL load only to render

    # start-up cost: pyrender and OpenGL load only to render
    from pyrender.shader_program import ShaderProgram, ShaderProgramCache

    class FloatFramebufferRenderer(Renderer):
        """pyrender's renderer with RGBA32F colour buffers read back as float32."""

        def _configure_main_framebuffer(self):
            size = (self.viewport_width, self.viewport_height)
            if self._main_fb is not None and size != self._main_fb_dims:
                self._delete_main_framebuffer()
            if self._main_fb is not None:
                return
            self._main_cb, self._main_db = GL.glGenRenderbuffers(2)
            self._main_fb = _framebuffer(self._main_cb, self._main_db, size, samples=0)
            self._main_cb_ms, self._main_db_ms = GL.glGenRenderbuffers(2)
            self._main_fb_ms = _framebuffer(self._main_cb_ms, self._main_db_ms, size, samples=4)
            self._main_fb_dims = size

        def _read_main_framebuffer(self, scene, flags):
            width, height = self._main_fb_dims
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb_ms)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb)
            GL.glBlitFramebuffer(
                0, 0, width, height, 0, 0, width, height, GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST
            )
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb)
            data = GL.glReadPixels(0, 0, width, height, GL.GL_RGBA, GL.GL_FLOAT)
            rgba = np.frombuffer(data, dtype=np.float32).reshape(height, width, 4)
            return np.flip(rgba, axis=0).copy(), None

    def _framebuffer(colour, depth, size, samples):
        for buffer, fmt in ((colour, GL.GL_RGBA32F), (depth, GL.GL_DEPTH_COMPONENT24)):
            GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, buffer)
            if samples:
                GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, samples, fmt, *size)
            else:
                GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, fmt, *size)
        framebuffer = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, framebuffer)
        GL.glFramebufferRenderbuffer(
            GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, colour
        )
        GL.glFramebufferRenderbuffer(
            GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, depth
        )
        return framebuffer

    class NotesModelProgram(ShaderProgram):
        """photofit's GLSL program; sets the model's uniforms whenever pyrender binds it."""

        def __init__(self, shading, defines, uniforms):
            defines = dict(defines)
            defines[f"SHADING_{shading.upper()}"] = 1
            super().__init__(
                str(GLSL_DIR / "notes_model.vert"),
                str(GLSL_DIR / "notes_model.frag"),
                defines=defines,
            )
            self.uniforms = uniforms

        def _load(self, shader_filename):
            source = Path(shader_filename).read_text()
            source = source.replace(
                "//INCLUDE notes_model.glsl", (GLSL_DIR / "notes_model.glsl").read_text()
            )
            version, rest = source.split("\n", 1)
            defines = "".join(f"#define {k} {v}\n" for k, v in self.defines.items())
            return f"{version}\n{defines}{rest}"

        def _bind(self):
            super()._bind()
            for name, value in self.uniforms.items():
                self.set_uniform(name, value)

    class NotesModelProgramCache:
        """Serves the notes' program for meshes, and pyrender's own for anything else."""

        def __init__(self, fallback, shading, uniforms):
            self.fallback = fallback
            self.shading = shading
            self.uniforms = uniforms
            self.programs = {}

        def get_program(self, vertex_shader, fragment_shader, geometry_shader=None, defines=None):
            if vertex_shader != "mesh.vert":
                return self.fallback.get_program(
                    vertex_shader, fragment_shader, geometry_shader, defines
                )
            key = tuple(sorted((defines or {}).items()))
            if key not in self.programs:
                self.programs[key] = NotesModelProgram(self.shading, defines or {}, self.uniforms)
            return self.programs[key]

        def clear(self):
            for program in self.programs.values():
                program.delete()
            self.programs = {}
            self.fallback.clear()

    class ParallelViewProgram(ShaderProgram):
        """pyrender's own program, its ``mesh.frag`` shading for a parallel view."""

        def __init__(self, vertex_shader, fragment_shader, geometry_shader, defines, view):
            super().__init__(vertex_shader, fragment_shader, geometry_shader, defines)
            self.view = view

        def _load(self, shader_filename):
            source = super()._load(shader_filename)
            if Path(shader_filename).name == "mesh.frag":
                source = parallel_view_source(source, self.view)
            return source

    class ParallelViewProgramCache(ShaderProgramCache):
        """pyrender's program cache, serving :class:`ParallelViewProgram` for ``mesh.frag``."""

        def __init__(self, view):
            super().__init__()
            self.view = view

        def get_program(self, vertex_shader, fragment_shader, geometry_shader=None, defines=None):
            if fragment_shader != "mesh.frag":
                return super().get_program(vertex_shader, fragment_shader, geometry_shader, defines)
            key = (vertex_shader, geometry_shader, tuple(sorted((defines or {}).items())))
            if key not in self._program_cache:
                files = [
                    str(Path(self.shader_dir) / name) if name else None
                    for name in (vertex_shader, fragment_shader, geometry_shader)
                ]
                self._program_cache[key] = ParallelViewProgram(*files, defines or {}, self.view)
            return self._program_cache[key]

    return FloatFramebufferRenderer, NotesModelProgramCache, ParallelViewProgramCache


#: The lobes ``glsl/notes_model.glsl`` evaluates, per kind; a material with another registry lobe
#: is rendered by the scanline shader instead (:func:`shader_of`).
GLSL_LOBES = {"diffuse": ("lambert",), "specular": ("phong", "blinn")}


def shader_of(renderer: str, material: Material) -> str:
    """Which shader renders ``material`` for ``renderer`` (the sidecar's ``truth.shader``):
    ``"glsl"`` (photofit's GLSL in pyrender), ``"scanline"`` (photofit's scanline shader: the
    ``scanline`` renderer, and ``pyrender-phong`` for a lobe the GLSL does not have) or
    ``"pyrender-pbr"`` (pyrender's own metallic-roughness shader)."""
    if renderer == "pyrender-pbr":
        return "pyrender-pbr"
    glsl = material.diffuse_lobe in GLSL_LOBES["diffuse"] and (
        material.specular_lobe in GLSL_LOBES["specular"] or material.ks == 0
    )
    return "glsl" if renderer == "pyrender-phong" and glsl else "scanline"


def _model_uniforms(material, light, camera):
    return {
        "light_direction": np.asarray(light.direction, np.float32),
        "light_colour": np.asarray(light.colour, np.float32),
        "ambient_colour": np.asarray(light.ambient, np.float32),
        "surface_colour": np.asarray(material.surface_colour, np.float32),
        "specular_tint": np.asarray(material.tint(), np.float32),
        "kd": float(material.kd),
        "ka": float(material.ka),
        "ks": float(material.ks),
        "shininess": float(material.shininess),
        "blinn": int(material.specular_lobe == "blinn"),
        "perspective": int(camera.is_perspective),
    }


@contextlib.contextmanager
def _float_renderer(width, height, program_cache=None):
    float_renderer = _renderer_classes()[0]
    with offscreen_renderer(width, height) as offscreen:
        # OSMesa contexts have framebuffer objects too; pyrender only assumes they do not
        offscreen._platform.supports_framebuffers = lambda: True
        offscreen._renderer.__class__ = float_renderer
        if program_cache is not None:
            if hasattr(program_cache, "fallback"):
                program_cache.fallback = offscreen._renderer._program_cache
            else:
                offscreen._renderer._program_cache.clear()
            offscreen._renderer._program_cache = program_cache
        yield offscreen


def render_pyrender_phong(
    mesh: TriangleMesh,
    camera: ImageCamera,
    material: Material,
    light: Light,
    shading: str = "phong",
) -> tuple[np.ndarray, np.ndarray]:
    """Render the notes' model with pyrender and photofit's GLSL shaders.

    A material with a lobe the GLSL does not have (:data:`GLSL_LOBES`; :func:`shader_of` says
    which) is rendered by photofit's scanline shader, :func:`photofit.raster.render`, whose
    coverage is 0 or 1 (no multisampling).

    Parameters
    ----------
    mesh : photofit.mesh.TriangleMesh
    camera : photofit.camera.Camera
    material : photofit.model.Material
    light : photofit.model.Light
        In camera space.
    shading : {"flat", "gouraud", "phong"}

    Returns
    -------
    image : (H, W, 3) float32
        Linear RGB, unclamped; premultiplied by coverage at the silhouette.
    coverage : (H, W) float32
        Covered fraction of each pixel (4x multisampling).
    """
    from ..raster import SHADING_MODES, render  # start-up cost: loads the numba kernels

    check_choice("shading", shading, SHADING_MODES)
    material.validate()
    light.validate()
    if shader_of("pyrender-phong", material) == "scanline":
        frame = render(mesh, camera, material, light, shading)
        return frame.image, frame.mask.astype(np.float32)
    cache_class = _renderer_classes()[1]
    cache = cache_class(None, shading, _model_uniforms(material, light, camera))
    scene = pyrender_scene(mesh, camera, light, ambient=np.zeros(3))
    with _float_renderer(camera.width, camera.height, cache) as offscreen:
        rgba, _ = offscreen.render(scene)
    return np.ascontiguousarray(rgba[..., :3]), np.ascontiguousarray(rgba[..., 3])


def pbr_material(material: Material) -> Any:
    """The pyrender metallic-roughness material standing in for a notes material.

    Base colour C_s * k_d, metallic 0. A microfacet lobe's roughness (the registry parameter
    ``alpha``) is its GGX alpha; else the lobe width follows the usual correspondence of a
    Phong exponent and a microfacet slope, :math:`\\alpha = \\sqrt{2 / (n + 2)}`. pyrender's
    shader squares its ``roughnessFactor`` into the GGX alpha, so the factor passed is
    :math:`\\sqrt{\\alpha}` (:math:`(2 / (n + 2))^{1/4}` for a Phong exponent).
    """
    import pyrender  # start-up cost: pyrender and OpenGL load only to render

    alpha = material.parameter("alpha")
    if alpha is None:
        alpha = (2.0 / (material.shininess + 2.0)) ** 0.5
    roughness = float(alpha**0.5)
    base = np.clip(np.asarray(material.surface_colour) * material.kd, 0.0, 1.0)
    return pyrender.MetallicRoughnessMaterial(
        baseColorFactor=[*base, 1.0], metallicFactor=0.0, roughnessFactor=roughness
    )


def render_pyrender_pbr(
    mesh: TriangleMesh, camera: ImageCamera, material: Material, light: Light
) -> tuple[np.ndarray, np.ndarray]:
    """Render with pyrender's own metallic-roughness shading (see :data:`PBR_OUTPUT_NOTE`).

    An orthographic camera's view vectors are its axis (:func:`parallel_view_source`).

    Returns
    -------
    image : (H, W, 3) float32
        ``x ** 2.2`` of pyrender's gamma-encoded, clamped output.
    coverage : (H, W) float32
    """
    material.validate()
    light.validate()
    scene = pyrender_scene(
        mesh,
        camera,
        light,
        material=pbr_material(material),
        ambient=np.asarray(light.ambient) * material.ka,
    )
    cache = None
    if not camera.is_perspective:
        cache = _renderer_classes()[2](np.asarray(camera.pose, float)[:3, 2])
    with _float_renderer(camera.width, camera.height, cache) as offscreen:
        rgba, _ = offscreen.render(scene)

    linear = decode(np.clip(rgba[..., :3], 0.0, 1.0), "gamma", 2.2)
    return np.ascontiguousarray(linear, dtype=np.float32), np.ascontiguousarray(rgba[..., 3])
