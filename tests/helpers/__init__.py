"""Shared test helpers, imported as ``from tests.helpers.<module> import ...``.

``tests/`` and its folders are packages, so test modules may share basenames across folders; the
repository root is on ``sys.path`` (``pythonpath = ["."]`` in pyproject.toml), so a new test file in
a folder without ``__init__.py`` (e.g. ``tests/faults/``) is still collected and can import these.

- ``scenes``: disk scenes for PIV (random/paper scenes, translation pairs, per-window truth).
- ``scenes_image``: smooth disk fields for the binarization tests.
- ``iohelpers``: sizes and frame generators of the small reader test videos.
- ``toy``: a kinematic toy collision with exact truth (t0, t_jam, E_T), as a frame source.
- ``md_reference``: slow NumPy/SciPy references for the MD kernels.
- ``synth``: a hand-made straight-line trajectory in paper units.
- ``disk_scenes``: rendered disk scenes with known centres for the detection tests.
- ``campaign``: toy collisions as .cine files and PNG folders for the campaign tests.

A collision's ground truth is public: ``granpiv.synth.truth``.
"""
