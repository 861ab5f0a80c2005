"""The SITL harness: simulated worlds, rendering, vehicle and autopilots, whole flights with
their reports, real firmware over its own simulator interfaces, and the benchmarks. It drives
the companion's own code; nothing outside it imports it."""
