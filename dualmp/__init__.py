"""dualmp: dual-process motion planning (neural System-1, CBF/MPC System-2, metacognitive control)."""
__version__ = "0.1.0"
