"""Drake-free motion planning for the R1-Lite: kinematics, IK, smoothing, safety filter."""
