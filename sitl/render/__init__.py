"""The camera: headless OpenGL rendering of a world, textures, the MJPEG stream, previews."""
