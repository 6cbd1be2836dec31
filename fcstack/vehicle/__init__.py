"""The vehicle as the MAVLink world sees it: modes, commands, parameters, missions, failsafes and the
smooth references they ask for. Sans-I/O: time comes in as arguments."""
