"""Jobs: measurements and calibrations are stored as jobs before they run, then executed
by a pool of worker processes off the request path (see ``runner``, ``worker``,
``lifecycle``, ``tasks``)."""
