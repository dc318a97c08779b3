"""The loop and the engines that run it: the loop's specification
(:class:`~ahvctl.sim.spec.LoopSpec`), the one builder, run preparation,
``simulate`` (``ct.input_output_response``), the sampled-data simulator,
the compiled batch engine, the paper's scenarios and the run metrics.
"""

__all__: list = []
