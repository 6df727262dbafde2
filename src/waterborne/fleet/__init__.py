"""waterborne.fleet"""
