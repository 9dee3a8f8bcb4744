"""omnivo.eval"""
