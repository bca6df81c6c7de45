"""The robot side: Dynamixel wire protocol, servo models, the emulated servo chain."""
