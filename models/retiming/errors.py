"""The retiming methods' errors: all are ``ValueError`` subclasses, so a caller
that only checks for bad input catches them all."""


class RetimingError(ValueError):
    """A chunk, reference or limit that a retiming method cannot use."""


class InfeasibleRetimingError(RetimingError):
    """The limits cannot all hold for this chunk (e.g. ``v_max`` needs a step
    longer than ``dt_max``)."""


class SolverFailedError(RetimingError):
    """The QP solver returned no usable answer (e.g. OSQP hit its iteration cap)."""

