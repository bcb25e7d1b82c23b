"""What every stage shares: errors, motion constants, the SMPL skeleton, rotations, atomic files, video, wording."""
