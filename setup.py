"""Builds the compiled parts: the tyre, a MuJoCo engine plugin (``sim/physics/tyre/mf_tyre.c``)
against the headers and library that the mujoco-core wheel ships, and plain Python
extensions for the closed loop's tick: the projector's walks (``tracks/_projection.c``),
EMRAC's tick (``emrac/_law.c``), the car's state reader (``sim/physics/_state.c``), the
EKF's arithmetic (``sim/sensing/_ekf.c``) and the sensors' tick (``sim/sensing/_suite.c``).
Everything else is in pyproject.toml.
"""

import os
import shutil
import sys
from importlib.util import find_spec
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

NEEDS = ("emrac-testbed: building the tyre plugin and the tick's C parts needs a C compiler "
         "(e.g. `apt-get install gcc`); found no {}")


def _mujoco_dir() -> Path:
    spec = find_spec("mujoco")  # located, not imported: only its files are needed
    if spec is None or not spec.submodule_search_locations:
        sys.exit("emrac-testbed: the build needs mujoco-core (pip installs it from "
                 "pyproject.toml's build requirements)")
    return Path(list(spec.submodule_search_locations)[0])


PLUGIN = "sim.physics.tyre.libmf_tyre"


class BuildExtensions(build_ext):
    """The plugin is a plain shared library (no Python module), linked against the mujoco
    wheel's library: MuJoCo loads it with ``mj_loadPluginLibrary``. The others are
    ordinary Python extensions."""

    def get_ext_filename(self, fullname: str) -> str:
        # Asked both with the full name and with its last part (distutils' build path).
        if fullname in (PLUGIN, PLUGIN.rpartition(".")[2]):
            return os.path.join(*fullname.split(".")) + ".so"
        return super().get_ext_filename(fullname)

    def build_extension(self, ext: Extension) -> None:
        compiler = self.compiler.compiler_so[0]  # what setuptools will run (CC, or cc)
        if shutil.which(compiler) is None:
            sys.exit(NEEDS.format(repr(compiler)))
        if ext.name == PLUGIN:
            mujoco_dir = _mujoco_dir()
            libraries = sorted(mujoco_dir.glob("libmujoco.so.*"))
            if not libraries or not (mujoco_dir / "include" / "mujoco" / "mjplugin.h").is_file():
                sys.exit(f"emrac-testbed: no MuJoCo headers and library in {mujoco_dir}")
            ext.include_dirs.append(str(mujoco_dir / "include"))
            ext.extra_objects.append(str(libraries[-1]))
        try:
            super().build_extension(ext)
        except Exception as exc:  # a compiler that fails to run, or a compile error
            sys.exit(f"emrac-testbed: building {ext.name} failed: {exc}")


# No floating-point contraction: the compiled parts must equal the Python expressions they
# replaced, bit for bit.
FLAGS = ["-O2", "-std=c99", "-Wall", "-ffp-contract=off"]

setup(
    ext_modules=[Extension(PLUGIN, sources=["sim/physics/tyre/mf_tyre.c"],
                           extra_compile_args=FLAGS, libraries=["m"]),
                 Extension("tracks._projection", sources=["tracks/_projection.c"],
                           extra_compile_args=FLAGS, libraries=["m"]),
                 Extension("emrac._law", sources=["emrac/_law.c"],
                           extra_compile_args=FLAGS, libraries=["m"]),
                 Extension("sim.physics._state", sources=["sim/physics/_state.c"],
                           extra_compile_args=FLAGS, libraries=["m"]),
                 Extension("sim.sensing._ekf", sources=["sim/sensing/_ekf.c"],
                           extra_compile_args=FLAGS),
                 Extension("sim.sensing._suite", sources=["sim/sensing/_suite.c"],
                           extra_compile_args=FLAGS, libraries=["m"])],
    cmdclass={"build_ext": BuildExtensions},
)
