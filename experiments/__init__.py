"""The thesis' experiments, one module each (``baltazar experiment NAME``).

An experiment is one subclass of :class:`experiments.base.Experiment` with ``@register``, in a module of this
package (every public module is imported on the first :func:`experiments.base.lookup`); the generic runner is
:mod:`experiments.runner`, the files it writes :mod:`experiments.outputs`.
"""
