"""``python -m vian_jax.motion.reference``: the motion adaptor's command line, as ``python -m vian_jax.reference``
(its code: `vian_jax.motion.reference_cli`)."""

if __name__ == "__main__":
    import sys

    from vian_jax.motion.reference_cli import main

    sys.exit(main())
