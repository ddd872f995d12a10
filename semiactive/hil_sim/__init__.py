"""semiactive.hil_sim"""
