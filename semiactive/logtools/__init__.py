"""Working with what the daemon records: replay, log info/export/cat (docs/logs.md).

A layer above the daemon: it runs the daemon's own cycle code on recorded frames
(:mod:`.replay`) and reads recordings only through :mod:`semiactive.recording`'s public reader.
Nothing below imports it; ``semiactive run`` never does.
"""
