"""`vian_jax.deploy`: the deployed controller (NumPy and onnxruntime only; no JAX, no MuJoCo).

Its code is `vian_jax.sim.deploy`; this module keeps the old name working for imports on the
robot's computer (``from vian_jax.deploy import Controller``): imported, it is that module itself.
"""

import sys

from vian_jax.sim import deploy as _module

sys.modules[__name__] = _module
