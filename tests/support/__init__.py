"""Support code the tests share (not tests): ``waiting`` (poll with a deadline), ``processes``
(gaitdeck in a child process; has a process ended), ``ideal_backend`` (a robot whose joints are
exactly at their goals, for the engine's logic)."""
