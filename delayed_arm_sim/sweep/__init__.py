"""``delayed-arm sweep``: many scenarios of the headless loop, on Dask workers.

- ``spec``: the sweep spec (YAML), checked, and its points in spec order;
- ``execute``: one point, the one function a worker runs, and the Dask client
  (an embedded ``LocalCluster`` or a scheduler);
- ``results``: ``results.csv``, written as points complete, resumed, sorted;
- ``figures``: a line plot (1-D grid), a heat map (2-D grid), a histogram;
- ``runner``: the command itself; ``delay_map``: the delay margins (``delayed-arm delay-map``).

Nothing here imports ROS: a worker needs only the package and its
requirements.
"""
