"""omnivo.vo"""
