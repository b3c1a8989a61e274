"""The numerical core: kernel, pseudoinverse, samples, Nyström fit, held-out estimator, metrics."""
