"""Motion-capture readers, retargeting to SMPL, the training cache and the data check."""
