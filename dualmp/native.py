"""The compiled hot loops (C, built by setup.py at install), imported in one place so that a
source tree run without building them fails with what to do instead of a bare ImportError."""
from __future__ import annotations

try:
    from ._routecore import project_window
    from .planners._filtercore import point_dist_list, search_batch, step_check
except ImportError as exc:  # a source tree run without installing
    raise ImportError("dualmp's C modules (dualmp/_routecore.c, dualmp/planners/_filtercore.c) are not built: "
                      "install the package (pip install -e .) or build them in place "
                      "(python setup.py build_ext --inplace)") from exc

__all__ = ["point_dist_list", "project_window", "search_batch", "step_check"]
