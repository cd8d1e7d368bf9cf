"""``delayed-arm sweep``: many scenarios of the headless loop, on Dask workers
(docs/SWEEPS.md).  Nothing here imports ROS: a worker needs only the package
and its requirements.
"""
