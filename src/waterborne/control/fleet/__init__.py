"""waterborne.control.fleet"""
