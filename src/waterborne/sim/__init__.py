"""waterborne.sim"""
