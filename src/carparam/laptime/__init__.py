"""Lap time: track files and the quasi-steady-state lap on the g-g-v envelope (``docs/laptime.md``)."""
