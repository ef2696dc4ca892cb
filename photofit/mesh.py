"""Triangle meshes: built-in primitives, loading through trimesh, and validation.

A :class:`TriangleMesh` holds float64 vertices, int32 faces and unit vertex normals. Primitives
carry their exact analytic normals (a sphere's normals are radial), so the shader's Phong mode
converges to the exact surface as the tessellation grows.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from .errors import PhotofitError
from .model import normalize

__all__ = ["TriangleMesh", "icosphere", "load_mesh", "MESH_SUFFIXES"]

#: File types photofit loads (through trimesh).
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")


#: The largest magnitude of a vertex coordinate (areas and normals square it; 1e308 overflows).
LARGEST_COORDINATE = 1e9


@dataclass(frozen=True)
class TriangleMesh:
    """An indexed triangle mesh with per-vertex unit normals.

    Parameters
    ----------
    vertices : (V, 3) array_like of float
    faces : (F, 3) array_like of int
        Counter-clockwise when seen from outside (front faces).
    vertex_normals : (V, 3) array_like of float, optional
        Unit normals; by default the area-weighted average of the adjacent face normals.
    name : str
        Where the mesh came from, for messages.
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_normals: np.ndarray | None = None
    name: str = "mesh"

    def __post_init__(self) -> None:
        vertices = np.ascontiguousarray(self.vertices, dtype=np.float64)
        faces = np.asarray(self.faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise PhotofitError(
                f"{self.name}: vertices must have shape (V, 3), got {vertices.shape}"
            )
        if faces.size == 0:
            raise PhotofitError(f"{self.name}: the mesh has no faces")
        if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
            raise PhotofitError(f"{self.name}: faces must be integer triangles of shape (F, 3)")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise PhotofitError(f"{self.name}: a face refers to a vertex that does not exist")
        if not np.all(np.isfinite(vertices)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(vertices), axis=1))[0])
            raise PhotofitError(f"{self.name}: vertex {bad} is not finite (NaN or inf)")
        if np.abs(vertices).max() > LARGEST_COORDINATE:  # its squares would overflow
            bad = int(np.flatnonzero(np.abs(vertices).max(axis=1) > LARGEST_COORDINATE)[0])
            raise PhotofitError(
                f"{self.name}: vertex {bad} is out of range (a coordinate above "
                f"{LARGEST_COORDINATE:g})"
            )
        faces = np.ascontiguousarray(faces, dtype=np.int32)
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", faces)
        if self.vertex_normals is None:
            normals = _area_weighted_vertex_normals(vertices, faces)
        else:
            normals = normalize(np.asarray(self.vertex_normals, dtype=np.float64))
            if normals.shape != vertices.shape:
                raise PhotofitError(f"{self.name}: vertex_normals must have the vertices' shape")
        object.__setattr__(self, "vertex_normals", np.ascontiguousarray(normals))

    @cached_property
    def face_normals(self) -> np.ndarray:
        """Unit normals of the faces, ``(F, 3)``, from the counter-clockwise winding."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return normalize(np.cross(b - a, c - a))

    @cached_property
    def face_centroids(self) -> np.ndarray:
        """Centroids of the faces, ``(F, 3)``."""
        return self.vertices[self.faces].mean(axis=1)

    def transformed(self, matrix: ArrayLike) -> TriangleMesh:
        """The mesh moved by a 4x4 rigid (or similarity) transform."""
        matrix = np.asarray(matrix, dtype=float)
        vertices = self.vertices @ matrix[:3, :3].T + matrix[:3, 3]
        normals = normalize(self.vertex_normals @ np.linalg.inv(matrix[:3, :3]))
        return TriangleMesh(vertices, self.faces, normals, self.name)


def _area_weighted_vertex_normals(vertices, faces):
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    weighted = np.cross(b - a, c - a)  # length = twice the face area
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], weighted)
    return normalize(normals)


#: The icosahedron photofit's spheres start from (trimesh's vertices and faces, written out:
#: building a sphere does not import trimesh).
_ICO_A, _ICO_B = 0.5257311121191336, 0.85065080835204
_ICOSAHEDRON_VERTICES = (
    (-_ICO_A, _ICO_B, 0.0),
    (_ICO_A, _ICO_B, 0.0),
    (-_ICO_A, -_ICO_B, 0.0),
    (_ICO_A, -_ICO_B, 0.0),
    (0.0, -_ICO_A, _ICO_B),
    (0.0, _ICO_A, _ICO_B),
    (0.0, -_ICO_A, -_ICO_B),
    (0.0, _ICO_A, -_ICO_B),
    (_ICO_B, 0.0, -_ICO_A),
    (_ICO_B, 0.0, _ICO_A),
    (-_ICO_B, 0.0, -_ICO_A),
    (-_ICO_B, 0.0, _ICO_A),
)
_ICOSAHEDRON_FACES = (
    (0, 11, 5),
    (0, 5, 1),
    (0, 1, 7),
    (0, 7, 10),
    (0, 10, 11),
    (1, 5, 9),
    (5, 11, 4),
    (11, 10, 2),
    (10, 7, 6),
    (7, 1, 8),
    (3, 9, 4),
    (3, 4, 2),
    (3, 2, 6),
    (3, 6, 8),
    (3, 8, 9),
    (4, 9, 5),
    (2, 4, 11),
    (6, 2, 10),
    (8, 6, 7),
    (9, 8, 1),
)


def _subdivide(vertices, faces):
    """Each face into four at its edges' midpoints, in trimesh's order (``remesh.subdivide``:
    the unique edges sorted by their second, then first vertex)."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, unique, inverse = np.unique(edges[:, ::-1], axis=0, return_index=True, return_inverse=True)
    middle = vertices[edges[unique]].mean(axis=1)
    m = inverse.reshape(-1, 3) + len(vertices)
    new_faces = np.column_stack(
        [
            faces[:, 0],
            m[:, 0],
            m[:, 2],
            m[:, 0],
            faces[:, 1],
            m[:, 1],
            m[:, 2],
            m[:, 1],
            faces[:, 2],
            m[:, 0],
            m[:, 1],
            m[:, 2],
        ]
    )
    return np.vstack((vertices, middle)), new_faces.reshape(-1, 3)


def _to_unit_sphere(vertices):
    length = np.sqrt(np.dot(vertices**2, [1, 1, 1]))
    return vertices + (vertices / length[:, None]) * (1.0 - length)[:, None]


def icosphere(
    subdivisions: int = 4, radius: float = 1.0, centre: ArrayLike = (0.0, 0.0, 0.0)
) -> TriangleMesh:
    """A sphere tessellated by subdividing an icosahedron, with exact radial normals.

    Each subdivision multiplies the face count by four: ``20 * 4**subdivisions`` faces
    (subdivisions=6 gives 81,920). The vertices and faces are trimesh's
    ``creation.icosphere`` exactly (a test compares them), computed here without importing
    trimesh (a third of a second at start-up).

    Parameters
    ----------
    subdivisions : int
        0 (an icosahedron) to 8.
    radius : float
    centre : (3,) array_like
    """
    if int(subdivisions) != subdivisions or not 0 <= subdivisions <= 8:
        raise PhotofitError(f"subdivisions: must be a whole number in 0..8, got {subdivisions}")
    if not np.isfinite(radius) or radius <= 0:
        raise PhotofitError(f"radius: must be a finite number > 0, got {radius}")
    vertices = np.array(_ICOSAHEDRON_VERTICES, dtype=np.float64)
    faces = np.array(_ICOSAHEDRON_FACES, dtype=np.int64)
    for _ in range(int(subdivisions)):
        vertices, faces = _subdivide(vertices, faces)
        vertices = _to_unit_sphere(vertices)
    if int(subdivisions) == 0:
        vertices = _to_unit_sphere(vertices)
    directions = normalize(vertices)
    vertices = np.asarray(centre, dtype=float) + radius * directions
    return TriangleMesh(
        vertices, faces, directions, name=f"icosphere(subdivisions={int(subdivisions)})"
    )


#: Lines of text mesh formats that name other files.
_REFERENCE_KEYWORDS = (b"mtllib", b"map_kd", b"map_ka", b"map_ks", b"map_bump", b"bump")


def _check_references(path, data):
    """Refuse a text mesh that names files outside its folder (absolute or ``..`` paths).

    photofit never opens them anyway (meshes are parsed without a resolver); a reference that
    tries to leave the folder is a sign of a hostile file and is reported as such.
    """
    for line in data.splitlines():
        words = line.strip().split(maxsplit=1)
        if len(words) == 2 and words[0].lower() in _REFERENCE_KEYWORDS:
            target = words[1].decode("utf-8", "replace").strip()
            parts = target.replace("\\", "/").split("/")
            if (
                os.path.isabs(target)
                or target.startswith(("/", "\\"))
                or ".." in parts
                or "://" in target
            ):
                raise PhotofitError(f"{path}: refers to a file outside its folder ({target!r})")


def _plain_obj(data):
    """(vertices, faces) of an OBJ file made only of ``v x y z`` and ``f i j k`` lines (1-based
    positive indices, no slashes) and comments, as trimesh reads it; None for anything else
    (trimesh reads that). Importing trimesh costs a third of a second at start-up."""
    vertex_rows, face_rows = [], []
    for line in data.splitlines():
        words = line.split()
        if not words or words[0].startswith(b"#"):
            continue
        if words[0] == b"v" and len(words) == 4:
            vertex_rows.append(words[1:])
        elif words[0] == b"f" and len(words) == 4 and all(w.isdigit() for w in words[1:]):
            face_rows.append(words[1:])
        else:
            return None
    if not vertex_rows or not face_rows:
        return None
    try:
        vertices = np.array(vertex_rows, dtype=np.float64)
    except ValueError:
        return None
    faces = np.array(face_rows, dtype=np.int64) - 1
    if faces.min() < 0 or faces.max() >= len(vertices):
        return None
    return vertices, faces


def load_mesh(path: str | os.PathLike[str], allow_non_manifold: bool = False) -> TriangleMesh:
    """Load a triangle mesh file (OBJ, PLY, STL, GLB/glTF, OFF) through trimesh.

    The file is parsed from its bytes without a resolver: no other file (material, texture,
    external buffer) and no network address is ever opened. Scenes with several geometries are
    merged. Vertex normals are the area-weighted averages of the adjacent face normals. Any
    problem gives a :class:`PhotofitError` naming the file: a parse error, no faces, a vertex
    that is not finite, a reference to a file outside the mesh's folder, or (unless
    ``allow_non_manifold``) an edge shared by more than two faces.
    """
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in MESH_SUFFIXES:
        raise PhotofitError(
            f"{path}: not a mesh file photofit reads (valid: {', '.join(MESH_SUFFIXES)})"
        )
    if not os.path.isfile(path):
        raise PhotofitError(f"{path}: no such file")
    with open(path, "rb") as handle:
        data = handle.read()
    if not data:
        raise PhotofitError(f"{path}: the file is empty")
    if suffix in (".obj", ".gltf"):
        _check_references(path, data)
    plain = _plain_obj(data) if suffix == ".obj" else None
    if plain is not None:  # only v and triangle f lines: read here, trimesh not imported
        vertices, faces = plain
    else:
        # start-up cost: trimesh (with SciPy, Pillow) loads only for files OBJ does not cover
        import trimesh

        try:
            loaded = trimesh.load(
                io.BytesIO(data), file_type=suffix[1:], force="mesh", process=False, resolver=None
            )
        except Exception as exc:  # trimesh raises many types for files it cannot parse
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise PhotofitError(f"{path}: cannot parse the mesh ({reason})") from None
        faces = getattr(loaded, "faces", None)
        vertices = getattr(loaded, "vertices", None)
    if faces is None or vertices is None or len(faces) == 0:
        raise PhotofitError(f"{path}: the mesh has no faces")
    mesh = TriangleMesh(np.asarray(vertices), np.asarray(faces), name=path)
    if not allow_non_manifold:
        edges = np.sort(mesh.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        shared = int(np.sum(counts > 2))
        if shared:
            raise PhotofitError(
                f"{path}: {shared} non-manifold edges (shared by more than two faces)"
            )
    return mesh
