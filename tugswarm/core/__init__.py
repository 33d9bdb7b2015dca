"""The pure core: no sockets, clocks, threads, files or zenoh (enforced by tests/test_architecture.py).

Everything here is fed timestamped inputs and returns outputs, so the same code runs in the live
daemon, in replay and in the lock-step fleet.
"""
