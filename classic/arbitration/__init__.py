"""Joymanuel arbitration (§B.4-B.5, §C.3-C.4.6): priorities, reflexes and the swept-footprint guard."""
