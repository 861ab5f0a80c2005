"""Whole flights: lockstep and as processes, their journal, metrics and reports."""
