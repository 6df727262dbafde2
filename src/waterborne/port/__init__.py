"""waterborne.port"""
