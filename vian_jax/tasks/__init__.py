"""The tasks: what is imitated and how a run of it is judged."""
