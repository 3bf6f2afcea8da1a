"""``python -m vian_jax.evaluate``: the evaluation command.

Its code is `vian_jax.learn.evaluate`; this module keeps the old name working, for the command line
and for imports (``from vian_jax.evaluate import evaluate``): imported, it is that module itself.
"""

import sys

from vian_jax.learn import evaluate as _module

if __name__ == "__main__":
    _module.main()
else:
    sys.modules[__name__] = _module
