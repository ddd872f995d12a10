"""semiactive.calibration"""
