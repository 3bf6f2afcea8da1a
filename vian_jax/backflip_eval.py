"""``python -m vian_jax.backflip_eval``: the backflip's evaluation and open-loop check.

Its code is `vian_jax.learn.backflip_eval`; this module keeps the old name working, for the command line
and for imports (``from vian_jax.backflip_eval import evaluate_run``): imported, it is that module itself.
"""

import sys

if __name__ == "__main__":  # the command: the libraries' start-up lines are silenced before its imports run
    from vian_jax import cli

    cli.quiet_third_party()
    from vian_jax.learn.backflip_eval import main

    main()
else:
    from vian_jax.learn import backflip_eval as _module

    sys.modules[__name__] = _module
