"""``python -m vian_jax.backflip_eval RUN_DIR | --open-loop``: the backflip's evaluation and open-loop check
(its code: `vian_jax.tasks.backflip.command`).

Only the command: importing this module does nothing; import `vian_jax.tasks.backflip.command` for its functions.
"""

if __name__ == "__main__":  # the libraries' start-up lines are silenced before the command's imports run
    from vian_jax import cli

    cli.quiet_third_party()
    from vian_jax.tasks.backflip.command import main

    main()
