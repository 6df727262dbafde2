"""waterborne.guidance"""
