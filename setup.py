"""Builds the compiled kernels (kinematics/_kernels.pyx); everything else is in pyproject.toml."""

from Cython.Build import cythonize
from setuptools import Extension, setup

setup(
    ext_modules=cythonize(
        [Extension("gaitdeck.kinematics._kernels", ["kinematics/_kernels.pyx"], extra_compile_args=["-O3"])],
        language_level=3,
    )
)
