"""The compiled modules: a source tree without them fails with what to do."""
from __future__ import annotations

import subprocess
import sys
import textwrap


def test_a_tree_without_the_built_modules_says_how_to_build_them(tmp_path):
    """With the C modules hidden, importing the planners names the modules and the commands."""
    code = textwrap.dedent("""
        import importlib.abc, sys
        class Hide(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path, target=None):
                if name in ("dualmp._routecore", "dualmp.planners._filtercore"):
                    raise ImportError(f"No module named {name!r}")
                return None
        sys.meta_path.insert(0, Hide())
        try:
            import dualmp.planners.neural
        except ImportError as exc:
            print(exc)
        else:
            print("imported")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "not built" in out and "pip install -e ." in out and "build_ext --inplace" in out


def test_the_built_modules_are_the_ones_the_planners_use():
    from dualmp import native, routing
    from dualmp.planners import neural

    assert neural.search_batch is native.search_batch and neural.step_check is native.step_check
    assert routing._project_window is native.project_window
