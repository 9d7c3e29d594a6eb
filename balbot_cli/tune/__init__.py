"""The search above the gate: ``balbot tune``'s gains, each candidate judged by the gate.

``space`` is the box that is searched and how a point of it becomes gains, ``search``
the seeded differential evolution and its ranking, ``dask`` its generations on a Dask
cluster (``docs/tune.md``).
"""
