"""Exo-H3 CAN bus: protocol codec, host-side driver and a simulated H3 main controller."""
