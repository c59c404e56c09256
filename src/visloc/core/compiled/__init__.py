"""The compiled half of the guaranteed core: the Numba kernels, on plain arrays and floats.

Each module here holds compiled (``njit``) functions and the thin Python wrappers that call
them; none imports anything of :mod:`visloc.core` outside this package (the Python API of
:mod:`visloc.core` imports them, never the reverse; ``docs/architecture.md`` checks it).
Nothing is imported here: ``import visloc.core.compiled`` loads neither NumPy nor Numba.
"""
