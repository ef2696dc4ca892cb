"""Regenerate every bundled sample, byte for byte: ``make samples`` (or run this file).

The meshes are written with trimesh; the captures with the real ``photofit synth`` command
line, with fixed seeds, so running this again gives identical files.
"""

import sys
from pathlib import Path

import trimesh
from photofit_cli.main import main as photofit

HERE = Path(__file__).resolve().parent

CAPTURES = {
    "matte-sphere.png": [
        "--kd",
        "0.8",
        "--ka",
        "0.05",
        "--colour",
        "0.8,0.7,0.6",
        "--light-dir",
        "0.4,0.3,0.87",
        "--size",
        "256",
    ],
    "glossy-sphere.png": [
        "--kd",
        "0.6",
        "--ka",
        "0.05",
        "--ks",
        "0.5",
        "--shininess",
        "40",
        "--colour",
        "0.9,0.5,0.2",
        "--light-dir",
        "0.3,0.5,0.8",
        "--size",
        "256",
    ],
    "capsule.png": [
        "--mesh",
        "{meshes}/capsule.obj",
        "--rotate",
        "70,0,30",
        "--kd",
        "0.7",
        "--ks",
        "0.3",
        "--shininess",
        "25",
        "--colour",
        "0.3,0.6,0.9",
        "--light-dir=-0.4,0.6,0.7",
        "--projection",
        "perspective",
        "--size",
        "256",
    ],
    "real-style.jpg": [
        "--kd",
        "0.7",
        "--ka",
        "0.05",
        "--ks",
        "0.35",
        "--shininess",
        "30",
        "--colour",
        "0.85,0.75,0.65",
        "--light-dir",
        "0.35,0.45,0.82",
        "--preset",
        "real-style",
        "--chart",
        "--margin",
        "1.9",
        "--size",
        "384",
        "--bracket=-2,-1,1,2",
        "--flat-field",
    ],
}


def make_meshes(folder):
    folder.mkdir(parents=True, exist_ok=True)
    trimesh.creation.icosphere(subdivisions=2).export(folder / "sphere-320.obj")
    trimesh.creation.capsule(height=1.0, radius=0.5, count=[24, 24]).export(folder / "capsule.obj")


def main(out=HERE):
    out = Path(out)
    meshes = out / "meshes"
    make_meshes(meshes)
    for seed, (name, args) in enumerate(CAPTURES.items()):
        args = [a.format(meshes=meshes) for a in args]
        status = photofit(["synth", *args, "--seed", str(seed), "--force", "-o", str(out / name)])
        if status:
            return status
    return photofit(
        [
            "synth",
            "--lights",
            "12",
            "--kd",
            "0.7",
            "--ks",
            "0.2",
            "--shininess",
            "20",
            "--colour",
            "0.7,0.7,0.7",
            "--size",
            "128",
            "--seed",
            "12",
            "--force",
            "-o",
            str(out / "lights12"),
        ]
    )


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
