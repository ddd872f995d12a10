"""semiactive.daemon"""
