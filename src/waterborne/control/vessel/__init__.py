"""waterborne.control.vessel"""
