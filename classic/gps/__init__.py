"""GPS inputs: NMEA 0183 (§2.8), WGS84 geodesy (§2.4.3, §2.15, §2.18), the initial-bias subtraction (§2.18.2)."""
