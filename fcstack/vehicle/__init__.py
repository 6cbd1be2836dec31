"""The vehicle as the MAVLink world sees it: modes, commands, parameters, missions, failsafes; sans-I/O.

Ground-station messages come in as pymavlink message objects with the time as an argument; replies and
events go out as message objects. ``Autopilot`` is the facade; the companion (``fcstack.runtime``)
asks it for each control step's reference and tells it what the board and navigation say.
"""
