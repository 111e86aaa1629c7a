# The runtime SIGKILLed while driving: the RoboteQ's own serial watchdog must stop the chair.
faults:
  - {kind: runtime_kill, at_s: 30.0}
