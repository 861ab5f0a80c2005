"""The simulated quadcopter: JSBSim dynamics, its flight controller, frame conventions."""
