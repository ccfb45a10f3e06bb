"""Running FMUs (FMI 2.0 / 3.0, co-simulation / model exchange) and mapping their variables to semantic names."""
