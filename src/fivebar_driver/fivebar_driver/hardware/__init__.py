"""The hardware seams: motor and sensor backends, and the CiA 402 drive backend."""
