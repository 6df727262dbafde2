"""waterborne.control.robust"""
