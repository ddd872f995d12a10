"""semiactive.control"""
