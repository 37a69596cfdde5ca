"""Discrete PID attitude controller with live-tunable parameters and reference profiles."""
