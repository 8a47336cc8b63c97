"""Identification of a platform from its logs (issue 11, the paper's future work).

- :mod:`~flatfloor.identification.excite`: the excitation scenario (``flatfloor identify --excite``);
- :mod:`~flatfloor.identification.data`: the log the estimator reads (:class:`IdentLog`);
- :mod:`~flatfloor.identification.sources`: that log from a run folder or a ROS 2 bag;
- :mod:`~flatfloor.identification.estimator`: the estimator (data in, estimates out);
- :mod:`~flatfloor.identification.output`: the identified platform file, written atomically.
"""
