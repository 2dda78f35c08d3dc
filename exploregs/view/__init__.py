"""``exploregs view``: a local web server that shows a run folder (splat, cameras, pair graph, coverage,
summary) or, with ``--connect``, the live fleet over Zenoh (the ground station's page)."""
