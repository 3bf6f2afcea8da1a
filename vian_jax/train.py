"""``python -m vian_jax.train``: the training command (its code: `vian_jax.learn.train`).

Only the command: importing this module does nothing; import `vian_jax.learn.train` for its functions.
"""

if __name__ == "__main__":  # the libraries' start-up lines are silenced before the command's imports run
    from vian_jax import cli

    cli.quiet_third_party()
    from vian_jax.learn.train import main

    main()
