"""The plants an experiment drives (kinematic and MuJoCo physics), the gravity compensation
of a floating base on its contacts, and the balance probe at the measured state."""
