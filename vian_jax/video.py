"""``python -m vian_jax.video``: the rollout video command.

Its code is `vian_jax.learn.video`; this module keeps the old name working, for the command line
and for imports (``from vian_jax.video import rollout_video``): imported, it is that module itself.
"""

import sys

from vian_jax.learn import video as _module

if __name__ == "__main__":
    _module.main()
else:
    sys.modules[__name__] = _module
