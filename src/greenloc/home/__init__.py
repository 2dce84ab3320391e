"""A user's home: its format, read and written, and nothing of any study.

- :mod:`greenloc.home.deployment`: ``deployment.toml`` (locations, access points,
  oracles and what switches them, ``[timing]``; the tables ``[controller]``,
  ``[method]`` and ``[live]`` kept for the layers that check them);
- :mod:`greenloc.home.folder`: a recording folder (``rss.csv``, ``oracles.csv``,
  ``labels.csv``, ``corrections.csv``, ``recording.toml``), windowed;
- :mod:`greenloc.home.example`: the example home shipped with greenloc
  (``data/example``) and its copy for a user (``greenloc example``);
- :mod:`greenloc.home.recording`: :class:`~greenloc.home.recording.House` and
  :class:`~greenloc.home.recording.Recording`, plain arrays;
- :mod:`greenloc.home.windows`, :mod:`greenloc.home.csvfile`: the windowing rules and
  the CSV reader the folder and the live service share;
- :mod:`greenloc.home.stream`: a stream of recordings cut into plays.

Every key, type, unit and default is in ``docs/format.md``. This package imports no
study (the SPHERE data, the simulator, the experiments, the reports): reading a
``deployment.toml`` loads neither pandas nor any of them. Import the modules
themselves; the package re-exports nothing.
"""
