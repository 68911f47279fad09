"""Independent ground truth for the ray tracer: Mitsuba 3 and closed-form irradiance."""
