# The software of every rule (`snakemake --sdm conda`): Python and pip from
# conda-forge; the Python packages from PyPI with the bounds of pyproject.toml.
# The exact versions the test suite passed with are in constraints.txt beside
# this file.  torch is pinned to 2.13.0 and taken from PyTorch's CPU-only wheel
# index (its CUDA build from PyPI is several GB and this workflow never uses
# a GPU).  dualmp itself is installed from the working copy by
# dualmp.post-deploy.sh (conda copies this file away, so a relative `-e ../..`
# here would not resolve).
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - setuptools>=68
  - pip:
      - --extra-index-url https://download.pytorch.org/whl/cpu
      - torch==2.13.0
      - numpy>=1.26
      - pandas>=2.1
      - pyarrow>=15
      - matplotlib>=3.8
      - casadi>=3.6.5
      - qpsolvers[piqp]>=4.3
      - piqp>=0.4
      - pyyaml>=6
      - jsonschema>=4
