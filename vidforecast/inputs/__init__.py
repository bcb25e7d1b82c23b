"""Where detections come from: FrankMocap outputs (read safely) and their writer.

A new estimator goes here and returns the same types (:class:`Detection`, :class:`MocapFrames`).
"""
