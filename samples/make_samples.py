"""Regenerate the bundled sample meshes (deterministic): ``python samples/make_samples.py``."""

from pathlib import Path

import trimesh

HERE = Path(__file__).parent


def main():
    meshes = HERE / "meshes"
    meshes.mkdir(exist_ok=True)
    trimesh.creation.icosphere(subdivisions=2).export(meshes / "sphere-320.obj")
    trimesh.creation.capsule(height=1.0, radius=0.5, count=[24, 24]).export(meshes / "capsule.obj")


if __name__ == "__main__":
    main()
