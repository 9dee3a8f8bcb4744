"""omnivo.nets"""
