"""Held-out evaluation: the SMPL protocol, the Human3.6M protocols, baselines and their tables.

- ``horizons``: the future frames (and milliseconds) every table reports;
- ``baselines``: zero-velocity and damped constant velocity, the reference forecasters, and
  ``line_baseline``: the least-squares line through the observed window;
- ``evaluate`` and ``report``: the SMPL held-out splits (``--protocol smpl``) and their tables;
- ``protocols``: the Human3.6M benchmark protocols (``h36m-euler``, ``h36m-3d``): registry,
  forecasters, runner and table, on
  ``h36m_data`` (subject folder, seeded test windows), ``h36m_angles`` (Euler-angle error) and
  ``h36m_positions`` (32-joint forward kinematics, MPJPE);
- ``score``, ``forecast_json``: a run's forecasts against its later observations; ``tracks``: a
  MOTChallenge tracks file against MOTChallenge ground truth (``score-tracks``).
"""
