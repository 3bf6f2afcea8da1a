"""`vian_jax.sim2sim`: the C-engine evaluation (run through python -m vian_jax.evaluate RUN_DIR engine=mujoco).

Its code is `vian_jax.learn.sim2sim`; this module keeps the old name working for imports
(``from vian_jax.sim2sim import Walk``): imported, it is that module itself.
"""

import sys

from vian_jax.learn import sim2sim as _module

sys.modules[__name__] = _module
