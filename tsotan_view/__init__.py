"""`tsotan view`: a mission in a web browser, live from its Zenoh keys or replayed from a result file.

The view only reads: it subscribes to the mission's keys and asks for the
mission's map and the robots' hellos, and it never puts, replies or declares
a token. `model` keeps what the page shows (no Zenoh), `follow` feeds it from
the bus, `replay` builds the same frames from a finished mission's result,
`server` serves the page and the frames, `command` is the command line.
"""
