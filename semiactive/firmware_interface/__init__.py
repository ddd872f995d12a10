"""semiactive.firmware_interface"""
