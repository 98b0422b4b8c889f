"""Peer implementations of jtether's fixed-length bead equations, for the work-precision benchmark (issue 5)."""
