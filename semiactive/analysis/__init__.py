"""semiactive.analysis"""
