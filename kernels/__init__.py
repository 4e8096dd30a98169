"""Warp kernels of warpdld, one module per physics term (imported as ``warpdld.kernels``).

Every kernel runs on the CPU and on CUDA from the same source. Modules:

- ``neighbours``: periodic / row-shifted boxes, counting-sort cell-list pair search, Verlet lists, brute force.
"""
