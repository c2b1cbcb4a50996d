"""forcelab: the application layer, above the rooms. The ``forcelab`` command line (``cli``),
gain tuning (``tune``, which runs trials and reads their metrics) and the live viewer
(``viewer``): the only code that uses both ``trials`` and ``analysis``."""
