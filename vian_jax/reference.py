"""``python -m vian_jax.reference CLIP``: a clip's reference (its code: `vian_jax.motion.reference_cli`;
the motion adaptor itself is `vian_jax.motion.reference`).

Only the command: importing this module does nothing; import `vian_jax.motion.reference` for its functions.
"""

if __name__ == "__main__":
    import sys

    from vian_jax.motion.reference_cli import main

    sys.exit(main())
