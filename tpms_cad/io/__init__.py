"""Files: STEP (write, read, header), STL, FEA decks, PNG renders, and the atomic writes all
of them go through."""
