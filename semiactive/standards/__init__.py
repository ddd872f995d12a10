"""semiactive.standards"""
