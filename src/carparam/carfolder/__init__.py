"""The car-folder commands: ``carparam check`` and ``carparam new-car``."""
