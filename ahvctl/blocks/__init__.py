"""The blocks of the loop: ``ct.nlsys`` systems with named signals and a
banner each (plant, NDO, controllers, actuators and sensors, sensor lag,
the linear DO, the discrete controller and NDOs), the trim of the plant
block, and the blocks' compiled kernels.
"""

__all__: list = []
