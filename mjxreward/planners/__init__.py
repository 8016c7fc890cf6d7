"""Sampling-based planners on the same scenes, as the baseline a learned policy is held to.

``ompl_adapter`` plans joint-space paths with OMPL's RRT-Connect (the optional ``planners`` extra:
``pip install -e ".[planners]"``); ``kinematics`` holds the MuJoCo-side pieces it needs
(collision checks with the env's exact rule, inverse kinematics, end-effector paths);
``certify`` checks a path's segments soundly, by clearance, for every planner's answer;
``smoothness`` scores a path's execution (duration at the top joint speed, squared jerk).
"""
