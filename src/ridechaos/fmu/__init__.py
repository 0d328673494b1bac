"""FMI: the half car (passive, or with a controller) exported as a co-simulation FMU (:mod:`.export`), and an
external co-simulation FMU as the plant of ridechaos's controllers (:mod:`.plant`)."""
