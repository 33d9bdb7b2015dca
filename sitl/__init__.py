"""SITL: a tug-and-barge world plus emulated ArduPilot Rover autopilots behind MAVLink endpoints.

The simulator never imports the tug's controller, estimator or node (tests/test_architecture.py):
it may share only geometry and configuration with tugswarm.
"""
