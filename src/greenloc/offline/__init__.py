"""A home's recordings, offline: ``greenloc fit`` (:mod:`greenloc.offline.fit`: the
starting model from the recordings) and ``greenloc run`` (:mod:`greenloc.offline.run`:
the adaptive localiser and its controller over the stream recordings, scored where
they have labels). The live service (:mod:`greenloc.live`) runs the same home online.
"""
