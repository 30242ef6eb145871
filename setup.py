"""The compiled part of dualmp (everything else is in pyproject.toml): the S1 safety
filter's hot loops and the route tracker's projection, built without floating-point
contraction so that their products and sums round as the Python they replace."""
from setuptools import Extension, setup

EXACT = ["-ffp-contract=off", "-fno-fast-math"]
setup(ext_modules=[Extension("dualmp.planners._filtercore", ["dualmp/planners/_filtercore.c"], extra_compile_args=EXACT),
                   Extension("dualmp._routecore", ["dualmp/_routecore.c"], extra_compile_args=EXACT)])
