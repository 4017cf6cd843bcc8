"""What the compiled laws, plants and integrators share: numba's flags (:mod:`.jit`), small
in-place linear algebra (:mod:`.linalg`) and the status codes a compiled function returns
instead of raising (:mod:`.status`).

Nothing is re-exported here, so that importing :mod:`mobman.numerics.status` does not load numba.
"""
