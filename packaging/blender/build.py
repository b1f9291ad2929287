"""Builds dist/crackle-blender-<version>.zip: a Blender 4.2+ extension (blender_manifest.toml,
the add-on's __init__.py, and wheels/: crackle's own wheel and the wheels it needs inside
Blender, which brings numpy itself).

    python packaging/blender/build.py [--out dist] [--pip .venv-blender/bin/pip]

The wheels inside Blender: scipy, gpytoolbox (remeshing; scs, scikit-image and theirs), for
CPython 3.11 on linux-x64 (the platform the crackle wheel is built for), numpy < 2 as Blender's.
Mitsuba, pyoidn, matplotlib and the command line's packages stay out: Blender renders itself.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
#: what crackle.blender imports at run time, beyond numpy (Blender's own)
RUNTIME = ["scipy", "gpytoolbox", "scikit-image"]
PLATFORM = "linux-x64"
PIP_PLATFORMS = ["manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_24_x86_64",
                 "manylinux_2_17_x86_64", "manylinux2014_x86_64", "linux_x86_64"]


def manifest(version: str, wheels: list[str]) -> str:
    lines = [
        'schema_version = "1.0.0"',
        'id = "crackle"',
        f'version = "{version}"',
        'name = "crackle"',
        'tagline = "Stress-driven surface crack patterns: mud, glaze and glass"',
        'maintainer = "crackle developers"',
        'type = "add-on"',
        'tags = ["Mesh", "Modeling"]',
        'blender_version_min = "4.2.0"',
        'license = ["SPDX:MIT"]',
        f'platforms = ["{PLATFORM}"]',
        "wheels = [",
        *[f'  "./wheels/{w}",' for w in wheels],
        "]",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "dist"))
    ap.add_argument("--pip", default=str(ROOT / ".venv-blender" / "bin" / "pip"))
    ap.add_argument("--maturin", default=shutil.which("maturin") or "maturin")
    a = ap.parse_args(argv)
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    out = Path(a.out)
    stage = out / "blender-wheels"
    shutil.rmtree(stage, ignore_errors=True)
    stage.mkdir(parents=True)
    subprocess.run([a.maturin, "build", "--release", "-q", "-o", str(stage), "-i", "python3.11"], cwd=ROOT, check=True)
    cmd = [a.pip, "download", "-q", "--only-binary=:all:", "--python-version", "3.11", "--implementation", "cp",
           "--abi", "cp311", "--abi", "abi3", "--abi", "none", "-d", str(stage), *RUNTIME, "numpy<2"]
    for p in PIP_PLATFORMS:
        cmd += ["--platform", p]
    subprocess.run(cmd, check=True)
    for w in stage.glob("numpy-*.whl"):  # Blender's own
        w.unlink()
    wheels = sorted(w.name for w in stage.glob("*.whl"))
    if not any(w.startswith("crackle-") for w in wheels):
        print("build.py: no crackle wheel was built", file=sys.stderr)
        return 1
    path = out / f"crackle-blender-{version}.zip"
    tmp = path.with_suffix(".zip.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("blender_manifest.toml", manifest(version, wheels))
        z.write(HERE / "__init__.py", "__init__.py")
        for w in wheels:
            z.write(stage / w, f"wheels/{w}", compress_type=zipfile.ZIP_STORED)
    tmp.replace(path)
    print(f"{path}: {len(wheels)} wheels, {path.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
