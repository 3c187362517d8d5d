"""Compiled kernels: one module per force family, named after its method.

Every function here takes flat NumPy arrays (never objects) and is compiled
with Numba.  Parallel loops write only to their own particle's slot.
"""
