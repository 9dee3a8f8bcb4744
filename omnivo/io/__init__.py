"""omnivo.io"""
