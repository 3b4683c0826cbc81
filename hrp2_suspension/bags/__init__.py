"""MCAP bags: the file format, the one-process run recorder, the live recorder and player nodes,
and the report rebuilt from a bag alone."""
