"""The exception type the twin raises for bad parameters and unsafe simulations."""


class SimulationError(ValueError):
    """A one-line error naming the parameter, bead or wall and the bad value."""
