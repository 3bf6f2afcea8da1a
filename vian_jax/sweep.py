"""``python -m vian_jax.sweep RUN_DIR...``: the seed table of run folders (its code: `vian_jax.learn.sweep`).

Only the command: importing this module does nothing; import `vian_jax.learn.sweep` for its functions.
"""

if __name__ == "__main__":  # the libraries' start-up lines are silenced before the command's imports run
    from vian_jax import cli

    cli.quiet_third_party()
    from vian_jax.learn.sweep import main

    main()
