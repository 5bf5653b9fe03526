"""Tasks: each a ``run(cfg)`` composing data -> predictor -> refiner -> trainer explicitly."""
