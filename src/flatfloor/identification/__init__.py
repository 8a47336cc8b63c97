"""Identification of a platform from its logs (issue 11, the paper's future work).

- :mod:`~flatfloor.identification.excite`: the excitation scenario (``flatfloor identify --excite``);
- :mod:`~flatfloor.identification.data`: the log the estimator reads (:class:`IdentLog`);
- :mod:`~flatfloor.identification.sources`: that log from a run folder or a ROS 2 bag;
- :mod:`~flatfloor.identification.estimator`: the estimator (data in, estimates out), built on
  :mod:`~flatfloor.identification.checks` (cleaning, refusals),
  :mod:`~flatfloor.identification.regressors` (flows, ramps, pulse responses),
  :mod:`~flatfloor.identification.windows` (nuisance projection),
  :mod:`~flatfloor.identification.gls` (weighted fits, clustered covariance),
  :mod:`~flatfloor.identification.wheel` (rotor),
  :mod:`~flatfloor.identification.rigid` (the rigid-body constraint, a diagnostic) and
  :mod:`~flatfloor.identification.result` (config and result types);
- :mod:`~flatfloor.identification.output`: the identified platform file, written atomically.
"""
