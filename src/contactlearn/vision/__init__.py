"""From camera images to keypoints (the optional ``[vision]`` extra: PyTorch and OpenCV).

- :mod:`.recordings`: what an RGB-D camera records, read and written: folders of colour
  PNG/JPEG + 16-bit depth PNG, ROS 1/2 bags and MCAP (``sensor_msgs/Image``,
  ``CompressedImage``, aligned depth, ``CameraInfo``, camera poses from ``/tf``);
- :mod:`.labels`: keypoints marked in one or two views -> 3-D -> every view, hidden where the
  depth image shows something in front: a training set;
- :mod:`.detector`: the heatmap keypoint CNN (sub-pixel peaks, a confidence per keypoint) and its
  files (a state dict beside a versioned JSON);
- :mod:`.train`: training it from scratch on the CPU, with augmentation.

``import contactlearn.vision`` imports neither PyTorch nor OpenCV; the functions that need them
import them, and say how to install them when they are missing.
"""

from __future__ import annotations
