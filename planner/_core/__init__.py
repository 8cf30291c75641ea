"""beatguard's private compiled core: the kernels (numba), their packed arguments, the table
layout, the kernels' cache and their warm-up. Not part of the public API: `beatguard` (the
package's `__init__`) chooses what is public.
"""

# First: installs the cache locator of the kernels before any kernel module is imported
# (numba picks a function's cache when the function is decorated).
from . import kernel_cache  # noqa: F401  isort: skip
