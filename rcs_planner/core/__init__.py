"""The core: generic optimal control with the sensitivity penalty (CasADi and NumPy only)."""
