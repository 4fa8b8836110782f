"""The physics: arm parameters (Table 1), the manipulator model (eqs. 6-8), the desired
trajectory (eq. 9), model mismatch and the robot family. Plain data and equations: no
simulator, no Gymnasium."""
