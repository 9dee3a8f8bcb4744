"""omnivo.stereo"""
