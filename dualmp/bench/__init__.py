"""Benchmarks (not tests): every `dualmp bench` target, measured side by side in one run.

One module per target: ``s2_solvers`` (s2), ``s1_models`` (s1), ``handover_sweep``
(handover), ``quality_runtime`` (quality), ``robustness`` (robust, on the
``tight_scenarios`` set), ``ood_threshold`` (ood); ``measure`` holds the rows
and report tail the S1 and S2 benchmarks share.
"""
