"""omnivo.synth"""
