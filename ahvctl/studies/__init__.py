"""Studies built on the engines: the paper's reproduction and its claims,
sweeps and Monte Carlo over the uncertainty box, the disturbance ablation,
the figures.
"""

__all__: list = []
