"""Simulation stage: the MuJoCo UR3 grasp-and-throw cell, its sensors and the Gymnasium env."""
