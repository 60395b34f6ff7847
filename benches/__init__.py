"""Benchmarks behind ``baltazar bench``: each prints medians and ratios against a baseline measured in the
same run (:mod:`benches.transport`, :mod:`benches.body`, :mod:`benches.learner`). Entry points: they may read
argv."""
