"""The one place JIT options live (fastmath off: it assumes no NaN/Inf)."""
JIT = dict(nogil=True, cache=True, error_model="numpy")
JIT_PARALLEL = {**JIT, "parallel": True}
