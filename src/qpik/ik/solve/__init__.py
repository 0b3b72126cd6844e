"""One-shot solvers: mink's ``solve_ik`` with qpik's assembly, and IK to convergence
(``solve_pose``)."""
