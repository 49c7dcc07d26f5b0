"""The edge server: offload front end, per-drone serving containers, resource allocator.

Imports ``a3d`` only.
"""
