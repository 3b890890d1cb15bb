"""Offline 2D keypoint detection: the persons of a photo and their keypoints, no Qt.

- :mod:`~contactlab.detect.blazepose`: mediapipe's packaged BlazePose and
  face models (imported on first use; a clear error when not installed);
- :mod:`~contactlab.detect.persons`: one photo, numpy in and out (keypoints
  in a box; persons found from faces);
- :mod:`~contactlab.detect.layouts`: BlazePose 33 to COCO-17 and BODY_25;
- :mod:`~contactlab.detect.project`: into a project (``contactlab detect``,
  Item > Detect keypoints): :func:`~contactlab.detect.project.detect_item`.
"""
