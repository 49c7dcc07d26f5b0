"""Camera sources behind one interface: a device or video (OpenCV/GStreamer), the HIL
camera topic, and replay of the frames recorded in a flight log. The newest frame wins."""

from onboard.io.camera.base import CameraError, CameraFrame, CameraSource, open_camera

__all__ = ["CameraError", "CameraFrame", "CameraSource", "open_camera"]
