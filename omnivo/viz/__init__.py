"""omnivo.viz"""
