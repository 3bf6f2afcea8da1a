"""``python -m vian_jax.play``: the C-engine player.

Its code is `vian_jax.learn.play`; this module keeps the old name working, for the command line
and for imports (``from vian_jax.play import play_video``): imported, it is that module itself.
"""

import sys

if __name__ == "__main__":  # the command: the libraries' start-up lines are silenced before its imports run
    from vian_jax import cli

    cli.quiet_third_party()
    from vian_jax.learn.play import main

    main()
else:
    from vian_jax.learn import play as _module

    sys.modules[__name__] = _module
