"""Forecast verification (seed sections 6.3.1, 6.5.2.1, 7.3.5-7.3.7).

Mergeable accumulators (:mod:`skycast.verify.accumulate`: ``init``, ``accumulate``, ``merge``,
``second_pass``, ``finish``) over (forecast, observed, reference) samples grouped by horizon and
sky condition (:mod:`skycast.verify.sky`); metric groups in a registry
(:mod:`skycast.verify.interface`, definitions in :mod:`skycast.verify.metrics`); forecast cubes
``(issue_time, horizon, target)`` against observation tables, chunk by chunk on Dask
(:mod:`skycast.verify.cube`).
"""
