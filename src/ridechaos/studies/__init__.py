"""Studies above both the analyses and the controllers: parameter maps (of the passive car and of the closed
loops), each point an ensemble member."""
