"""Measuring results: the independent B-rep check, STEP checks, morphology, the level-constant
calibration and compression FEA."""
