"""What accuracy costs in time (``cost``) and the performance table (``bench``)."""
