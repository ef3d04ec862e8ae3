"""The wire contract: names, QoS, message conversions, parameter specs."""
