"""The outputs: files written atomically, the run's tables and the figures. They
read the physics core's results and import no command."""
