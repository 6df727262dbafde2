"""waterborne.scenario"""
