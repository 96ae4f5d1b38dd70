"""The world the car drives in: road and traffic, the gym env, the dashcam camera and its renderer,
the views that turn the simulator into frames (notebook 01)."""
