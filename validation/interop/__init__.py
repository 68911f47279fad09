"""Interoperation with programs this project did not write: the scene out (``export``), their
renders in (external engines)."""
