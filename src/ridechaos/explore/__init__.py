"""Interactive exploration: the computations behind `ridechaos explore` (:mod:`.compute`, no web dependency) and
its panel/bokeh app (:mod:`.app`)."""
