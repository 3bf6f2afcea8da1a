"""``python -m vian_jax.export RUN_DIR``: the export command, policy.onnx and policy_deploy.json (its code: `vian_jax.learn.export`).

Only the command: importing this module does nothing; import `vian_jax.learn.export` for its functions.
"""

if __name__ == "__main__":  # the libraries' start-up lines are silenced before the command's imports run
    from vian_jax import cli

    cli.quiet_third_party()
    from vian_jax.learn.export import main

    main()
