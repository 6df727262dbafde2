"""waterborne.vessel"""
