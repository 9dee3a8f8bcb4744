"""omnivo.viz: pictures. ``omnivo.viz.plots``: matplotlib (Agg) PNG figures of trajectory evaluations."""
