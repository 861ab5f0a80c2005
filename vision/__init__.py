"""Vision stage: camera frames to Left / Middle / Right optical flow (paper, II.E).

Import the modules themselves (``beesight.vision.pipeline``, ``.types``, ...): importing the
package loads nothing else, so that a stage reading only the types does not load OpenCV."""
