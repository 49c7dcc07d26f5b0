"""Closed-loop studies: grids of virtual-time flights over seeds, summarised with 95%
intervals, on local worker processes or a Ray cluster (``a3d study NAME``)."""
