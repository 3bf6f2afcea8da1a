"""``python -m vian_jax.evaluate RUN_DIR``: the evaluation command (its code: `vian_jax.learn.evaluate`).

Only the command: importing this module does nothing; import `vian_jax.learn.evaluate` for its functions.
"""

if __name__ == "__main__":  # the libraries' start-up lines are silenced before the command's imports run
    from vian_jax import cli

    cli.quiet_third_party()
    from vian_jax.learn.evaluate import main

    main()
