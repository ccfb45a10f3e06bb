"""The stages: one module per stage of the registry, named after the stage."""
