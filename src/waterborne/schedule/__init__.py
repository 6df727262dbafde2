"""waterborne.schedule"""
