"""``python -m vian_jax.play RUN_DIR``: the C-engine player (its code: `vian_jax.learn.play`).

Only the command: importing this module does nothing; import `vian_jax.learn.play` for its functions.
"""

if __name__ == "__main__":  # the libraries' start-up lines are silenced before the command's imports run
    from vian_jax import cli

    cli.quiet_third_party()
    from vian_jax.learn.play import main

    main()
