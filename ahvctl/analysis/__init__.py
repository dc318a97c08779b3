"""Analysis of the loop at trim: linearisations, eigenvalues and DC gains
(:mod:`~ahvctl.analysis.linear`), stability margins, linear and simulated.
"""

__all__: list = []
