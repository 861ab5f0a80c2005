"""The one frame -> setpoint loop: the camera adapter, the failsafe rules, the guard, the
setpoint stream, the loop itself, its events, statistics and per-frame logs."""
