"""The compiled part of dualmp (everything else is in pyproject.toml): the S1 safety
filter's candidate search, built without floating-point contraction so that its
products and sums round as the Python reference's do."""
from setuptools import Extension, setup

setup(ext_modules=[Extension("dualmp.planners._filtercore", ["dualmp/planners/_filtercore.c"],
                             extra_compile_args=["-ffp-contract=off", "-fno-fast-math"])])
