"""Real autopilot firmware in the loop: the harness as the physics of an ArduPilot or PX4 SITL."""
