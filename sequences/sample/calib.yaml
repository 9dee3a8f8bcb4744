baseline: 0.2
fps: 10.0
name: sample
notes: made by tools/make_sample_sequence.py
