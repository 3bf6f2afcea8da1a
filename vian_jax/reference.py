"""``python -m vian_jax.reference CLIP``: a clip's reference (the command line of
`vian_jax.motion.reference_cli`).

The motion adaptor's code is `vian_jax.motion.reference`; this module keeps the old name working,
for the command line and for imports (``from vian_jax.reference import build_reference``):
imported, it is that module itself.
"""

import sys

from vian_jax.motion import reference as _module

if __name__ == "__main__":
    from vian_jax.motion.reference_cli import main

    sys.exit(main())
else:
    sys.modules[__name__] = _module
