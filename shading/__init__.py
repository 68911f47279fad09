"""What every renderer shares: the camera, the illumination equation, light sampling,
random numbers, the render plan and image I/O."""
