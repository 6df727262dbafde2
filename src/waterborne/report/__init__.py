"""waterborne.report"""
