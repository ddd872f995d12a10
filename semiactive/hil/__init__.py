"""semiactive.hil"""
