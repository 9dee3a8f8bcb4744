"""omnivo.train"""
