"""Numba kernels. Nothing here knows about scenes, YAML or xarray.

Submodules import only numpy, numba and ``_jit``; the public wrappers in the
packages above import them lazily so that ``import membrane_nb`` compiles
nothing.
"""
