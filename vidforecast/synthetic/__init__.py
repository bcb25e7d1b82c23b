"""The synthetic demo sample: a scene, mocap-driven mannequins, estimator-like detections, the clip."""
