"""Build hook: compiles the C observer core (``fmu/src/fto_core.c``, ``fto_arm.c``, the rigid-body terms
``fto_rbd.c`` and the struct layout table ``fto_layout.c``) into the package.

The result, ``fto_fmi/_fto_core<EXT_SUFFIX>``, is a plain shared library (no Python C API inside) that
``fto_fmi/core.py`` loads with ctypes: a C compiler is needed at install time only. The same two C files
are the sources of the FMUs; ``-ffp-contract=off`` keeps both builds bit-identical (no fused multiply-add).

A second, small extension module, ``fto_fmi._fto_step``, is the per-sample step through the CPython API
(``fmu/src/python/fto_step.c``: only the glue; it is compiled with the same core sources and flags, so it
runs the same C as the ctypes library, on contexts that library set up). It needs Python's headers; where
they are missing it is skipped with a warning (``optional``) and ``fto_fmi/sample_step.py`` keeps to ctypes.
"""

from __future__ import annotations

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

SOURCES = ["fmu/src/fto_core.c", "fmu/src/fto_arm.c", "fmu/src/fto_rbd.c", "fmu/src/fto_layout.c",
           "fmu/src/fto_rng.c", "fmu/src/fto_plant_n.c", "fmu/src/fto_live.c"]
HEADERS = ["fmu/src/fto_core.h", "fmu/src/fto_arm.h", "fmu/src/fto_scenario_paper.h", "fmu/src/fto_rbd.h",
           "fmu/src/fto_layout.h", "fmu/src/fto_rng.h", "fmu/src/fto_plant_n.h", "fmu/src/fto_live.h"]

CORE = "fto_fmi._fto_core"
STEP_GLUE = "fmu/src/python/fto_step.c"

UNIX_FLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math",
              "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
MSVC_FLAGS = ["/O2", "/fp:precise", "/W3"]


class BuildCore(build_ext):
    """build_ext with warning/FP flags chosen by compiler family (gcc/clang vs MSVC)."""

    def build_extensions(self) -> None:
        msvc = self.compiler.compiler_type == "msvc"
        for ext in self.extensions:
            ext.extra_compile_args = list(MSVC_FLAGS if msvc else UNIX_FLAGS)
            if not msvc:
                ext.libraries = ["m"]
        super().build_extensions()

    def get_export_symbols(self, ext: Extension) -> list[str]:
        if ext.name == CORE:  # a ctypes library, not a Python module: there is no PyInit_ symbol to export
            return []
        return super().get_export_symbols(ext)


setup(
    ext_modules=[Extension(CORE, sources=SOURCES, depends=HEADERS, include_dirs=["fmu/src"]),
                 Extension("fto_fmi._fto_step", sources=[STEP_GLUE, *SOURCES], depends=HEADERS,
                           include_dirs=["fmu/src"], optional=True)],
    cmdclass={"build_ext": BuildCore},
)
