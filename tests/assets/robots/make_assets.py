"""Convert the test robots to USD exactly as users do, with NVIDIA's converters.

The converters depend on ``usd-exchange``, which ships its own ``pxr``; beside
usd-core (cadlink's) they fail on import, so they live in an environment of
their own::

    python3 -m venv /tmp/converters
    /tmp/converters/bin/pip install mujoco-usd-converter urdf-usd-converter
    python tests/assets/robots/make_assets.py /tmp/converters/bin

``mesh_arm.urdf`` and its STL meshes are written first by ``mesh_arm.py``
(with the project's environment: it needs trimesh and manifold3d).

The converted assets are committed under ``converted/`` (with ``VERSIONS``,
the converter versions that made them), so the tests need neither the
converters nor their ``pxr``.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: source -> (converter, output folder under converted/)
ROBOTS = {"arm.xml": ("mujoco_usd_converter", "mjcf"), "arm.urdf": ("urdf_usd_converter", "urdf"),
          "mesh_arm.urdf": ("urdf_usd_converter", "mesh_urdf")}


def main(bindir: str) -> None:
    """Convert every robot with the converter found in ``bindir``."""
    out = HERE / "converted"
    shutil.rmtree(out, ignore_errors=True)
    versions = []
    for source, (tool, folder) in ROBOTS.items():
        subprocess.run([str(Path(bindir) / tool), str(HERE / source), str(out / folder)],
                       check=True)
        dist = tool.replace("_", "-")
        version = subprocess.run([str(Path(bindir) / "python"), "-c",
                                  f"import importlib.metadata as m; print(m.version('{dist}'))"],
                                 check=True, capture_output=True, text=True).stdout.strip()
        versions.append(f"{source}: {dist} {version}")
    (out / "VERSIONS").write_text("\n".join(versions) + "\n")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(Path(sys.executable).parent))
