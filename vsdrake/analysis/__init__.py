"""Analyses that combine the maps and the control laws (pure numpy, above both in the import graph).

- :mod:`vsdrake.analysis.local_minima`: the critical points of the camera-adjustment loop (section 7.2.1).
"""
