"""Frame sources: the simulated conveyor, RealSense cameras and recordings, behind one protocol."""
