"""``python -m vian_jax.evaluate``: the evaluation command.

Its code is `vian_jax.learn.evaluate`; this module keeps the old name working, for the command line
and for imports (``from vian_jax.evaluate import evaluate``): imported, it is that module itself.
"""

import sys

if __name__ == "__main__":  # the command: the libraries' start-up lines are silenced before its imports run
    from vian_jax import cli

    cli.quiet_third_party()
    from vian_jax.learn.evaluate import main

    main()
else:
    from vian_jax.learn import evaluate as _module

    sys.modules[__name__] = _module
