"""Video items without Qt: frames read on demand (:mod:`.frames`), per-frame keypoints
(:mod:`.keypoints`) and contact spans on a pair (:mod:`.spans`). See docs/video.md."""
