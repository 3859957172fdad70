"""havsim's HTTP API (FastAPI) and the ``havsim`` command; imports ``worker`` and ``solver``, never the reverse."""
