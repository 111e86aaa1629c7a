"""The virtual chair: the simulator behind pseudo-terminals that speak the devices' protocols, and faults."""
