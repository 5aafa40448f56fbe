"""common: the plumbing every part of the toolkit shares, and nothing else.

Modules
-------
errors      InputError, the base of every part's bad-input error (a CLI tells them from bugs); SetupError
cli         the one CLI house: one-line usage errors, run() (exit 2 bad input, 1 bug + traceback, 130 Ctrl-C),
            the flag validators (positive_int, fraction, int_range, fractions, image_size, ...)
types       array aliases for type hints (FloatArray, BoolArray, IntArray)
files       atomic writes (one temp-name pattern, fsync, plain permissions), check_writable,
            folders replaced whole, leftovers of killed writers removed; user JSON files read with a one-line error
images      PNG encoding, atomic PNG writes, RGB and depth-PNG reading (RGB everywhere)
recording   rerun recordings saved atomically; the workstation camera's view logged one way
scaleout    run independent jobs on a local process pool or a Ray cluster, surviving dead workers

It owns no robotics, no file formats and no world facts.  Layers: ``errors``, ``types``,
``files``, ``cli``, ``images`` and ``scaleout`` import nothing of the toolkit but each other (every
package, ``geometry`` included, may import them); ``recording`` also uses
``geometry`` for the back-projection of depth.
"""
