"""Foxglove telemetry: each frame's messages (``messages``), the MCAP file and live server
they go to (``sinks``), and the topics and layout (``layout``)."""
