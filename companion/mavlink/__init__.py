"""The MAVLink adapter: the dialect, transports (udp, tcp, serial, in memory), the link
(encode, parse, sequence, signing, the tlog) and the autopilot's state as the link reads it.
Nothing outside this package calls pymavlink."""
