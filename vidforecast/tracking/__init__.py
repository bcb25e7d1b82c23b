"""People across frames: detections linked into tracks with stable ids."""
