"""The CUDA backend (``run.backend: cuda``): the engine's kernels on an NVIDIA GPU, with numba-cuda.

An optional layer: ``import membrane_nb`` does not load it, and nothing outside
:mod:`membrane_nb.engine` imports it. :mod:`.kernels` holds the device code (it knows nothing of
scenes, states or datasets); :mod:`.backend` keeps a state's arrays on the device and advances
them. The CPU engine stays the reference: a scene means the same on both backends, and the
random numbers are the CPU engine's, compiled for the device from the same source
(docs/architecture.md, "The CUDA backend").
"""
