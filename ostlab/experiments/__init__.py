"""Experiments: the paper's section 5 reproduced, and the sweep machinery they run on (SPEC.md ch. 19).

- :mod:`.sweep`: tasks keyed by a content hash, a result store on disk, and executors (serial,
  a local process pool, a Dask cluster) that all give the same results byte for byte (R1920-R1925).
- :mod:`.methods`: what each compared method (C, H, G, L and the provable bounds) computes for a
  scenario, and which ones are available in this build (R1930-R1934).
- :mod:`.paper`: the paper's design, the analysis of its claims, and the report folder (R1940-R1949).
"""
