"""Generic tools that know nothing of the AHV: Lie derivatives and relative
degrees, fixed-step RK4 with switches, the scheduled interconnect, what a
block declares about itself, the study runner, atomic writes, the lock
of a study's output directory, memory estimates.
"""

__all__: list = []
