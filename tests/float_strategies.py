"""Hypothesis strategies of floats shared by the test packages."""

from hypothesis import strategies as st


def normal_floats(lo: float, hi: float):
    """Floats in [lo, hi], 0 or of magnitude above 1e-100: XLA:CPU flushes subnormal
    results to zero (NumPy's references and the NumPy bridge do not), and products of
    smaller numbers would be."""
    return st.floats(lo, hi).map(lambda x: 0.0 if abs(x) < 1e-100 else x)
