"""FMI: the half car (passive, or with a controller) exported as a co-simulation FMU (:mod:`.export`)."""
