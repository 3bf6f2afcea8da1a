"""``python -m vian_jax.play``: the C-engine player.

Its code is `vian_jax.learn.play`; this module keeps the old name working, for the command line
and for imports (``from vian_jax.play import play_video``): imported, it is that module itself.
"""

import sys

from vian_jax.learn import play as _module

if __name__ == "__main__":
    _module.main()
else:
    sys.modules[__name__] = _module
