"""Exact analysis of linear delay-differential equations: spectra, delay margins, crossings."""
