#!/usr/bin/env bash
# Run by Snakemake once, in the new conda env, from the working directory (the
# repository root): install dualmp from this working copy, editable, so the
# rules' `dualmp` command runs the checked-out code.  Its dependencies are in
# dualmp.yaml already.
set -euo pipefail
python -m pip install --no-deps --no-build-isolation -e .
