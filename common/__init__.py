"""common: the plumbing every part of the toolkit shares, and nothing else.

Modules
-------
scaleout    run independent jobs on a local process pool or a Ray cluster, surviving dead workers

It owns no robotics, no file formats and no world facts; it must not import
any other package of the toolkit.
"""
