"""Which source joint stands for each SMPL joint, per skeleton family (data, not code).

SMPL joints a skeleton lacks are left out: the retargeting shares the rotation of unmapped
spine joints between their neighbours and keeps unmapped end joints (hands, feet) straight.
"""

from __future__ import annotations

from vidforecast.datasets.retarget import JointMap

# Bandai-Namco Research Motion (BVH): root + Hips, Spine, Chest, Neck, Head, Shoulder/UpperArm/
# LowerArm/Hand, UpperLeg/LowerLeg/Foot/Toes. Its Hand and Head end sites have zero length, so
# SMPL's hands stay straight.
BANDAI_NAMCO = JointMap("bandai_namco", {
    "pelvis": "Hips", "spine3": "Chest", "neck": "Neck", "head": "Head",
    "left_hip": "UpperLeg_L", "left_knee": "LowerLeg_L", "left_ankle": "Foot_L", "left_foot": "Toes_L",
    "right_hip": "UpperLeg_R", "right_knee": "LowerLeg_R", "right_ankle": "Foot_R", "right_foot": "Toes_R",
    "left_collar": "Shoulder_L", "left_shoulder": "UpperArm_L", "left_elbow": "LowerArm_L", "left_wrist": "Hand_L",
    "right_collar": "Shoulder_R", "right_shoulder": "UpperArm_R", "right_elbow": "LowerArm_R", "right_wrist": "Hand_R",
})
