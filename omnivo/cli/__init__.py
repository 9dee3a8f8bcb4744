"""omnivo.cli"""
