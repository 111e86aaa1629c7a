"""Perception from the tilted laser (App. C.2, §C.4.5-C.4.6): scanner geometry, curbs, obstacles, memories."""
