"""The operator surfaces: the `freegrasp` CLI and the viser console."""
