"""The companion process that runs on a board: camera and MAVLink adapters, the one avoidance
loop, failsafes, missions, and the board's commands (``beesight fly``, ``replay``, ``config``)."""
