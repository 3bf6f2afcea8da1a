"""``python -m vian_jax.train``: the training command.

Its code is `vian_jax.learn.train`; this module keeps the old name working, for the command line
and for imports (``from vian_jax.train import run``): imported, it is that module itself.
"""

import sys

if __name__ == "__main__":  # the command: the libraries' start-up lines are silenced before its imports run
    from vian_jax import cli

    cli.quiet_third_party()
    from vian_jax.learn.train import main

    main()
else:
    from vian_jax.learn import train as _module

    sys.modules[__name__] = _module
