"""Dynamixel servos: the wire protocol (``packets``, ``instructions``, ``errors``), the models'
control tables and motor data (``models``), and an emulated chain on a pty (``emulator``).

The real bus is driven by :mod:`gaitdeck.hardware.backends.dynamixel` with the official SDK.
"""
