"""Archive, readers and writers: all file and network I/O of skycast lives here.

May use ``skycast.config`` types; never imports the orchestrator.
"""
