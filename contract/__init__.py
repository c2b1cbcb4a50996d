"""contract: what the rooms (sim2d, controllers, trials, analysis) agree on, as data.

Every room may import it and it imports none of them. It holds the log's topics and their JSON
Schemas (``topics``), the ``trial`` and ``outcome`` metadata records with their versioned schemas
(``records``), the names that cross rooms (``vocabulary``: controller ids in order, outcomes,
sensor ranges) and the run directory's file layout and safe file I/O (``files``). The written
statement of it is docs/log-format.md.
"""
