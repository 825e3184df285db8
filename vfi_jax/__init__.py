"""vfi_jax — multi-contact posture generation with vector-field inequalities, in JAX.

Importing the package turns on JAX's float64 support (``jax_enable_x64``): the tight
no-sliding constraint and the τ back-off loop need double precision, and users should
not have to remember a flag. float32 stays available by passing float32 arrays.
"""

import jax

jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"
