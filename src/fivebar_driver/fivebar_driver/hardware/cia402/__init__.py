"""CiA 402 drives over CANopen: the protocol and the motor backend."""
