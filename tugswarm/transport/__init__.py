"""Impure adapters: sockets, serial ports, zenoh sessions and clocks. Small, few branches."""
