"""Capture: choosing lights and pixels, the adaptive loop of Figure 3, rigs."""
