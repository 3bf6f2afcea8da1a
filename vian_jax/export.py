"""``python -m vian_jax.export``: the export command (policy.onnx, policy_deploy.json).

Its code is `vian_jax.learn.export`; this module keeps the old name working, for the command line
and for imports (``from vian_jax.export import export_run``): imported, it is that module itself.
"""

import sys

if __name__ == "__main__":  # the command: the libraries' start-up lines are silenced before its imports run
    from vian_jax import cli

    cli.quiet_third_party()
    from vian_jax.learn.export import main

    main()
else:
    from vian_jax.learn import export as _module

    sys.modules[__name__] = _module
