"""``python -m vian_jax.train``: the training command.

Its code is `vian_jax.learn.train`; this module keeps the old name working, for the command line
and for imports (``from vian_jax.train import run``): imported, it is that module itself.
"""

import sys

from vian_jax.learn import train as _module

if __name__ == "__main__":
    _module.main()
else:
    sys.modules[__name__] = _module
