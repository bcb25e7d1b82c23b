"""Which source joint stands for each SMPL joint, per skeleton family (data, not code).

SMPL joints a skeleton lacks are left out: the retargeting shares the rotation of unmapped
spine joints between their neighbours and keeps unmapped end joints (hands, feet) straight.
"""

from __future__ import annotations

from vidforecast.datasets.retarget import JointMap

# Bandai-Namco Research Motion (BVH): root + Hips, Spine, Chest, Neck, Head, Shoulder/UpperArm/
# LowerArm/Hand, UpperLeg/LowerLeg/Foot/Toes. Its Hand and Head end sites have zero length, so
# SMPL's hands stay straight.
BANDAI_NAMCO = JointMap(
    "bvh",
    {
        "pelvis": "Hips",
        "spine3": "Chest",
        "neck": "Neck",
        "head": "Head",
        "left_hip": "UpperLeg_L",
        "left_knee": "LowerLeg_L",
        "left_ankle": "Foot_L",
        "left_foot": "Toes_L",
        "right_hip": "UpperLeg_R",
        "right_knee": "LowerLeg_R",
        "right_ankle": "Foot_R",
        "right_foot": "Toes_R",
        "left_collar": "Shoulder_L",
        "left_shoulder": "UpperArm_L",
        "left_elbow": "LowerArm_L",
        "left_wrist": "Hand_L",
        "right_collar": "Shoulder_R",
        "right_shoulder": "UpperArm_R",
        "right_elbow": "LowerArm_R",
        "right_wrist": "Hand_R",
    },
)

# Human3.6M (Martinez et al.'s 32 joints): its shoulders (LeftShoulder) sit at the neck and
# its Spine at the hips, so SMPL's collars and lower spine follow their neighbours.
H36M = JointMap(
    "h36m32",
    {
        "pelvis": "Hips",
        "spine3": "Spine1",
        "neck": "Neck",
        "head": "Head",
        "left_hip": "LeftUpLeg",
        "left_knee": "LeftLeg",
        "left_ankle": "LeftFoot",
        "left_foot": "LeftToeBase",
        "right_hip": "RightUpLeg",
        "right_knee": "RightLeg",
        "right_ankle": "RightFoot",
        "right_foot": "RightToeBase",
        "left_shoulder": "LeftArm",
        "left_elbow": "LeftForeArm",
        "left_wrist": "LeftHand",
        "left_hand": "L_Wrist_End",
        "right_shoulder": "RightArm",
        "right_elbow": "RightForeArm",
        "right_wrist": "RightHand",
        "right_hand": "R_Wrist_End",
    },
)

# CMU (ASF/AMC and the exp-map text share the 38 ASF joint names; a joint sits at the start
# of its bone). The clavicles start at the thorax, so SMPL's collars follow it.
CMU38 = JointMap(
    "cmu38",
    {
        "pelvis": "root",
        "spine3": "thorax",
        "neck": "upperneck",
        "head": "head",
        "left_hip": "lfemur",
        "left_knee": "ltibia",
        "left_ankle": "lfoot",
        "left_foot": "ltoes",
        "right_hip": "rfemur",
        "right_knee": "rtibia",
        "right_ankle": "rfoot",
        "right_foot": "rtoes",
        "left_shoulder": "lhumerus",
        "left_elbow": "lradius",
        "left_wrist": "lwrist",
        "left_hand": "lfingers",
        "right_shoulder": "rhumerus",
        "right_elbow": "rradius",
        "right_wrist": "rwrist",
        "right_hand": "rfingers",
    },
)
CMU_ASF = JointMap("asf", CMU38.joints)

# CMU's own BVH export of the same skeleton (01_01.bvh), with its BVH names.
CMU_BVH = JointMap(
    "bvh",
    {
        "pelvis": "Hips",
        "spine3": "Spine1",
        "neck": "Neck1",
        "head": "Head",
        "left_hip": "LeftUpLeg",
        "left_knee": "LeftLeg",
        "left_ankle": "LeftFoot",
        "left_foot": "LeftToeBase",
        "right_hip": "RightUpLeg",
        "right_knee": "RightLeg",
        "right_ankle": "RightFoot",
        "right_foot": "RightToeBase",
        "left_shoulder": "LeftArm",
        "left_elbow": "LeftForeArm",
        "left_wrist": "LeftHand",
        "left_hand": "LFingers",
        "right_shoulder": "RightArm",
        "right_elbow": "RightForeArm",
        "right_wrist": "RightHand",
        "right_hand": "RFingers",
    },
)
