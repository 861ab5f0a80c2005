"""Every ``beesight bench`` command: benchmarks that print figures."""
