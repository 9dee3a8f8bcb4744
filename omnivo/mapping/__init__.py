"""omnivo.mapping"""
