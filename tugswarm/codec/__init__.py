"""Pure translation between wire bytes (MAVLink, zenoh payloads) and the core's events and commands."""
