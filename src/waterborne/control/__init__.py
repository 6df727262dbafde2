"""waterborne.control"""
