"""How many local worker processes a run may start (kept import-free: the command line reads it at start-up)."""

MAX_WORKERS = 64  # each holds a renderer (~100 MB); a run also never starts more workers than it has tasks
