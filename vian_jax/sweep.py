"""``python -m vian_jax.sweep RUN_DIR...``: the seed table of run folders (vian_jax.learn.sweep)."""

if __name__ == "__main__":
    from vian_jax.learn.sweep import main

    main()
