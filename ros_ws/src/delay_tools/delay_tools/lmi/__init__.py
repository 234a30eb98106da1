"""The LMIs of the papers and the corrected one: Bahrami (9)-(13), Jensen, Gomez Theorem 4."""
