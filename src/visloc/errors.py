"""Exceptions visloc raises on purpose."""


class UserError(ValueError):
    """Bad input from the user (a file, a field, a value): printed as one clear line."""


class InconsistencyWarning(UserWarning):
    """Contraction emptied a box: the data contradict the model (map, sensors, bounds)."""


class CacheWarning(UserWarning):
    """The compiled kernels cannot be cached on disk: every process compiles them again."""
