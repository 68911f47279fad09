"""The reference store and the validation suite (tasks in, results out)."""
