"""Designs and margins of the laws: linearisation along q_r, spectral design, law margins."""
