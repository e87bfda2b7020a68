"""Peer implementations of the same model for benchmarks/run.py (not used by the package).

``PEER_CASE``: the config overrides under which the peers' equations are
sepjax's. The numba loop (and scipy, which calls its right-hand side) has no
added mass and no nose lift beyond the cross-flow law, so the comparison
rows run the default case with the UUV's and the sub-vehicle's added mass
and the nose lift off (MODEL.md §4.6–4.8); there numba agrees with sepjax
to rounding, which benchmarks/run.py checks.
"""

PEER_CASE = ("uuv.added_mass=[0.0, 0.0, 0.0]", "sub.added_mass=false", "sub.nose_lift_slope=0.0")
