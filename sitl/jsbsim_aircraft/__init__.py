"""A JSBSim aircraft under the broadcasts: our loiter autopilot (autopilot.py) flying a JSBSim airframe
(fdm.py), recorded once per run and sampled as the true aircraft (path.py)."""
