"""The exact interference detector (pair algorithms, broad phase, containment)."""
